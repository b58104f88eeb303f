# sim_follower: the simulated follower robot behind the serial protocol (docs/protocol.md).
# The gateway reaches it as socket://<host>:<port> (sim profile: socket://sim_follower:5770).
scenario: scenarios/sim_default.yaml   # its world and loop; relative to the config dir
host: 127.0.0.1                        # 0.0.0.0 under compose (SIM_FOLLOWER_HOST)
port: 5770
step_hz: 100.0                         # world step rate [Hz]
truth_hz: 20.0                         # sim/truth rate [Hz]
seed: 0                                # sensor noise seed
sim:
  telemetry_hz: 30.0                   # one VL53L0X 33 ms timing budget per reading
  robot:
    width_m: 0.200                     # Table 1
    depth_m: 0.250                     # Table 1
    track_m: 0.200
    max_wheel_mps: 0.5
    wheel_accel_mps2: 1.0
    lift_travel_m: 0.300
    max_lift_mps: 0.050
    arm_travel_m: 0.250
    max_arm_mps: 0.050
    outrigger_travel_s: 1.0
  sensors:
    fov_deg: 25.0                      # VL53L0X datasheet
    range_m: 2.0
    rays_per_cone: 5
    noise_fraction: 0.05               # datasheet Table 12: 4 % (white) to 7 % (grey)
# model: the Python firmware model (services/sim_follower/firmware.py); simavr: the real
# firmware's ELF on the simavr harness (make firmware firmware-sim; docs/firmware.md).
firmware: model                        # SIM_FOLLOWER_FIRMWARE
simavr:
  harness: null                        # null: firmware/sim/build/lfr-simavr, /usr/local/bin
  elf: null                            # null: firmware/build/lfr-follower.elf, /usr/local/share/lfr
  report_us: 2000                      # driver report period [simulated us]
  speed: 1.0                           # simulated s per wall s (0: unpaced)
  boot_hold_ms: 200                    # MCU in reset after a connection (the bootloader)
