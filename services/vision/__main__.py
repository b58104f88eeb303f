from services.vision.service import main

main()
