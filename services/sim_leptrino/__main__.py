from services.sim_leptrino.service import main

main()
