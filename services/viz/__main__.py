from services.viz.service import main

main()
