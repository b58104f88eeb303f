# leader_sensor: Leptrino FFS055YA501U6 grip force capture (paper section 2.3). Hardware default;
# the sim profile overrides the port with socket://sim_leptrino:5760 (LEADER_SENSOR_PORT).
port: /dev/ttyACM0
read_timeout_s: 0.005        # one port read waits at most this long (6 frames at 1.2 kHz)
startup_timeout_s: 10.0
status_period_s: 1.0         # leader/force_status period
backoff_initial_s: 0.2       # reconnect delay, doubling up to backoff_max_s
backoff_max_s: 5.0
session:
  reply_timeout_s: 0.5
  drain_quiet_s: 0.05        # silence after STOP that ends the drain
  drain_max_s: 1.0
  bad_state_retry_s: 0.05    # delay before resending after result 04
  max_attempts: 5
  stall_timeout_s: 0.5       # no data frame this long while streaming = link lost
processing:
  zero_samples: 200          # host-side zero offset (OPENRDC uses 200); ~0.17 s at 1.2 kHz
  decimation: 1              # publish every frame (1.2 kHz); e.g. 12 for 100 Hz
  decimation_mode: pick      # pick: last frame of each window; mean: boxcar over it
