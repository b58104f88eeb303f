# Paper section 5.4 (Scenario 3, Figures 18-19): the operator means to move and keeps
# commanding forward motion although an obstacle is ahead. Values against
# config/estimator.yaml:
#   move:        step 450 mm, fx 12 N, nothing in range      -> raw M = 1, A = -1, R = -1
#   approach:    distance 1.6 -> 0.1 m in 10 s (0.15 m/s closing): R rises from -0.75
#                (VF, between VSl..M) through 0 to 0.75 (VN)
#   at obstacle: distance 0.1 m held, 0 m/s                   -> R = 0.5 (VN, VSl)
# The move segment is >= 6 s so the n = 30 history is full of "safe" before the approach.
name: scenario3_obstacle
description: >
  Moving forward towards an obstacle straight ahead; the operator keeps pushing forward all
  the way to it and stays pushing when the follower is at it.
segments:
  - label: move
    duration_s: 8.0
    intention: move
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 450.0
  - label: approach
    duration_s: 10.0
    intention: move
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 450.0
    obstacle:
      distance_m: 1.6
      distance_end_m: 0.1
  - label: at_obstacle
    duration_s: 4.0
    intention: move
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 450.0
    obstacle:
      distance_m: 0.1
      velocity_mps: 0.0
noise:
  force_n: 0.3
  step_length_mm: 4.0
  distance_m: 0.005
# The world for the simulated follower (lfr sim --scenario): a box straight ahead in an open
# space. Under move the follower drives at 0.2 m/s (config/motion.yaml); its front (x = 0.125
# m at the start, Table 1 depth 250 mm) is 3.1 m from the box face at x = 3.2 m, which the
# front sensors see from 2 m (VL53L0X range) at about t = 5.5 s and the risk's VF peak
# (1.2 m) reaches at about t = 9.5 s; then the risk rises and motion slows and stops it.
world:
  robot_start: {x_m: 0.0, y_m: 0.0, heading_rad: 0.0}
  boxes:
    - {x_m: 3.4, y_m: 0.0, width_m: 0.4, depth_m: 1.2}
