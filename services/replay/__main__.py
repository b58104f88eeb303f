from services.replay.service import main

main()
