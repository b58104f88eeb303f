# sim_leptrino: the simulated Leptrino sensor on TCP; the driver opens socket://<host>:<port>.
# Fault control: one line per command on control_port, e.g. `echo "corrupt 5" | nc host 5761`
# (corrupt N, drop N, garbage N, nak N, bad_state N, overload|sensor_error|freeze on|off,
# disconnect, stats).
scenario: scenarios/sim_default.yaml   # relative to the config dir
host: 127.0.0.1                        # 0.0.0.0 under compose (SIM_LEPTRINO_HOST)
port: 5760
control_port: 5761
batch_s: 0.002                         # frames due go out every 2 ms, a few at a time, as over USB
device:
  rate_hz: 1200.0          # SPEC-PFS080 output rate
  rated_force_n: 500.0     # OPENRDC's ratings for the FFS055YA501U6
  rated_moment_nm: 4.0
  grip_height_m: 0.005     # moments of the grip force applied 5 mm above the sensor origin
  model: FFS055YA501U6
  serial: SIM00001
  firmware: "1.31"
  filter_code: 2           # 100 Hz, the factory default (MAN-CFS)
  hands_off_after_start_s: 0.5  # the operator lets go while the sensor connects: the host's
                                # zero offset (200 frames, 0.17 s) never swallows a held force
  seed: 0
