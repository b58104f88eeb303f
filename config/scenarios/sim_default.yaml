# The default looping session of the sim profile (lfr sim, compose profile sim): the operator
# stands, drives forward down a corridor past a walking person toward a box, turns left
# away from it, operates the arm, and stands again; then the session repeats (loop: true),
# and the simulated follower is put back at robot_start at each repeat.
#
# Inputs against config/estimator.yaml and config/motion.yaml (dead band 2 N):
#   move:        fx 12 N, step 450 mm  -> 0.02 m/s/N * 10 N = 0.2 m/s forward
#   turn_left:   fx 6 N, fy 8 N        -> 0.08 m/s and 0.48 rad/s (left)
#   operate_arm: fx 6 N, fz 12 N, legs together (100 mm) -> arm 8 mm/s out, lift 20 mm/s up
# The world: a 2.4 m wide corridor (walls at y = +-1.2 m, x = -1 ... 5 m, closed at x = 5 m),
# a 0.4 x 0.6 m box centred at x = 3.5 m, and a person (r = 0.25 m) crossing the corridor at
# x = 2.2 m at 0.6 m/s from t = 5 s: in front of the follower at about t = 7.5 s, when the
# follower is about 1 m from it (inside the VL53L0X's 2 m range).
name: sim_default
description: >
  Looping sim session: stand, drive forward past a crossing pedestrian toward a box, turn
  left away from it, operate the arm with the outriggers down, stand.
loop: true
segments:
  - label: stop
    duration_s: 3.0
    intention: stop
    force_n: [0.0, 0.0, 0.0]
    step_length_mm: 100.0
  - label: move
    duration_s: 8.0
    intention: move
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 450.0
  - label: turn_left
    duration_s: 3.0
    intention: move
    force_n: [6.0, 8.0, 0.0]
    step_length_mm: 450.0
  - label: operate_arm
    duration_s: 8.0
    intention: operate_arm
    force_n: [6.0, 0.0, 12.0]
    step_length_mm: 100.0
  - label: stop
    duration_s: 3.0
    intention: stop
    force_n: [0.0, 0.0, 0.0]
    step_length_mm: 100.0
noise:
  force_n: 0.3
  step_length_mm: 4.0
world:
  robot_start: {x_m: 0.0, y_m: 0.0, heading_rad: 0.0}
  walls:
    - {x0_m: -1.0, y0_m: 1.2, x1_m: 5.0, y1_m: 1.2}
    - {x0_m: -1.0, y0_m: -1.2, x1_m: 5.0, y1_m: -1.2}
    - {x0_m: 5.0, y0_m: -1.2, x1_m: 5.0, y1_m: 1.2}
    - {x0_m: -1.0, y0_m: -1.2, x1_m: -1.0, y1_m: 1.2}
  boxes:
    - {x_m: 3.5, y_m: 0.0, width_m: 0.4, depth_m: 0.6}
  movers:
    - {x_m: 2.2, y_m: -1.5, vx_mps: 0.0, vy_mps: 0.6, radius_m: 0.25, start_s: 5.0}
