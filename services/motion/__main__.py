from services.motion.service import main

main()
