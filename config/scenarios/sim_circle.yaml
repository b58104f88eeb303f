# A follower that keeps driving: the operator stands for 2 s, then steers it round a small
# circle for a minute, in a room with nothing within the ToF sensors' 2 m range; then the
# session repeats. The compose fault tests use it (LFR_SIM_SCENARIO=sim_circle) so that every
# case finds the wheels turning at once instead of waiting for the drive of sim_default.
#
# Inputs against config/estimator.yaml and config/motion.yaml (dead band 2 N):
#   circle: fx 6 N, fy 8 N, step 450 mm -> 0.08 m/s forward and 0.48 rad/s left: wheels
#           about 0.03 and 0.13 m/s on a circle of radius ~0.17 m about the start.
name: sim_circle
description: >
  Looping sim session for fault tests: stand 2 s, then drive round a small circle in an
  empty room for 60 s.
loop: true
segments:
  - label: stop
    duration_s: 2.0
    intention: stop
    force_n: [0.0, 0.0, 0.0]
    step_length_mm: 100.0
  - label: circle
    duration_s: 60.0
    intention: move
    force_n: [6.0, 8.0, 0.0]
    step_length_mm: 450.0
noise:
  force_n: 0.3
  step_length_mm: 4.0
world:
  robot_start: {x_m: 0.0, y_m: 0.0, heading_rad: 0.0}
  walls:
    - {x0_m: -5.0, y0_m: 5.0, x1_m: 5.0, y1_m: 5.0}
    - {x0_m: -5.0, y0_m: -5.0, x1_m: 5.0, y1_m: -5.0}
    - {x0_m: 5.0, y0_m: -5.0, x1_m: 5.0, y1_m: 5.0}
    - {x0_m: -5.0, y0_m: -5.0, x1_m: -5.0, y1_m: 5.0}
