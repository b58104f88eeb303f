from services.intention.service import main

main()
