from services.sim_follower.service import main

main()
