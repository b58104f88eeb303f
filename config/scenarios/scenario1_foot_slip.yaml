# Paper section 5.2 (Scenario 1, Figures 14-15): the operator means to operate the arm.
# Inputs: stop -> operate arm -> a 1 s foot slip (big step: the inputs say "move") -> operate
# arm. Each steady segment is >= 6 s so that the n = 30 history (6 s at 0.2 s) is full of
# arm operation before the slip. Values against config/estimator.yaml's membership functions:
#   stop:        step 100 mm (S = 1), no force      -> raw M = -1, A = 0 (stop)
#   operate arm: step 100 mm, fx 6 N, fz 12 N       -> raw M = -1, A = 1 (operate_arm)
#   foot slip:   step 450 mm (B = 1), same force    -> raw M = 0.6, A = -1 (move)
name: scenario1_foot_slip
description: >
  Operating the arm with the legs together; the foot slips for 1 s (step length jumps to
  450 mm) while the grip force stays, then the operator recovers and goes on with the arm.
segments:
  - label: stop
    duration_s: 4.0
    intention: operate_arm
    force_n: [0.0, 0.0, 0.0]
    step_length_mm: 100.0
  - label: operate_arm
    duration_s: 8.0
    intention: operate_arm
    force_n: [6.0, 0.0, 12.0]
    step_length_mm: 100.0
  - label: foot_slip
    duration_s: 1.0
    intention: operate_arm
    misoperation: true
    force_n: [6.0, 0.0, 12.0]
    step_length_mm: 450.0
  - label: operate_arm
    duration_s: 8.0
    intention: operate_arm
    force_n: [6.0, 0.0, 12.0]
    step_length_mm: 100.0
noise:
  force_n: 0.3
  step_length_mm: 4.0
# The world for the simulated follower (lfr sim --scenario): a safe open space, a 12 x 8 m
# room whose walls stay beyond the 2 m VL53L0X range while the follower works the arm in place.
world:
  robot_start: {x_m: 0.0, y_m: 0.0, heading_rad: 0.0}
  walls:
    - {x0_m: -4.0, y0_m: 4.0, x1_m: 8.0, y1_m: 4.0}
    - {x0_m: -4.0, y0_m: -4.0, x1_m: 8.0, y1_m: -4.0}
    - {x0_m: 8.0, y0_m: -4.0, x1_m: 8.0, y1_m: 4.0}
    - {x0_m: -4.0, y0_m: -4.0, x1_m: -4.0, y1_m: 4.0}
