# motion service: the motion generator (services/motion/generator.py) at a fixed rate.
rate_hz: 50.0                   # motion/command rate [Hz]
follower_state_max_age_s: 0.5   # older follower/state is not trusted for the outriggers [s]
input_poll_s: 0.005             # between ticks, decode arriving inputs this often [s]
params:
  dead_band_n: 2.0              # force dead band [N]
  forward_gain_mps_per_n: 0.02  # forward speed per newton beyond the dead band
  turn_gain_radps_per_n: 0.08
  arm_gain_mps_per_n: 0.002
  lift_gain_mps_per_n: 0.002
  max_forward_mps: 0.3
  max_turn_radps: 1.0
  max_wheel_speed_mps: 0.4
  max_arm_mps: 0.03
  max_lift_mps: 0.03
  forward_accel_mps2: 0.5
  turn_accel_radps2: 2.0
  arm_accel_mps2: 0.1
  lift_accel_mps2: 0.1
  emergency_decel_mps2: 2.0     # stop, stale estimate and TTC stops brake at this rate
  emergency_turn_decel_radps2: 8.0
  track_width_m: 0.200          # Table 1 footprint width
  risk_distance_m: 0.6          # avoid_during_movement: a closer sensor blocks motion toward it
  keep_out_m: 0.15              # every driving behavior: a closer sensor blocks motion toward it
  min_risk_scale: 0.25
  ttc_stop_s: 1.0               # full stop below this time-to-collision [s]
  estimate_max_age_s: 0.5       # intention runs at 5 Hz: 2.5 periods
  force_max_age_s: 0.2
  obstacles_max_age_s: 0.3
  command_deadline_s: 0.1
  clock_tolerance_s: 0.05       # an input stamped further ahead of now counts as stale
  outrigger_travel_s: 1.5       # assumed when follower/state is missing or stale
  max_step_s: 0.1
