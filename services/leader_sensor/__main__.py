from services.leader_sensor.service import main

main()
