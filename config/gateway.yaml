# gateway: bus <-> follower serial link (docs/protocol.md). Hardware default; the sim profile
# overrides port_url with socket://sim_follower:<port> (GATEWAY_PORT_URL).
port_url: /dev/ttyACM0
baudrate: 115200
write_timeout_s: 0.5
poll_s: 0.002
status_period_s: 1.0
link:
  stale_after_s: 0.06       # STOP after three silent 50 Hz periods: wheels at rest within 0.1 s
  stop_repeat_s: 0.1
  command_max_age_s: 0.25   # a command stamped longer ago is never forwarded, whatever its deadline
  clock_tolerance_s: 0.05   # nor one stamped further ahead (clocks: docs/reliability.md)
  ready_timeout_s: 3.0
  telemetry_timeout_s: 0.5
  backoff_initial_s: 0.5
  backoff_max_s: 8.0
obstacle:
  window_s: 0.4      # least-squares slope over 0.4 s (~12 readings at 30 Hz): lag ~0.2 s
  max_gap_s: 0.5
  max_samples: 32
  min_samples: 4     # no velocity from fewer readings (a target entering range, the 2 m edge)
