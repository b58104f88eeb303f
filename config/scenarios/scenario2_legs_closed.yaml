# Paper section 5.3 (Scenario 2, Figures 16-17): the operator means to move.
# Inputs: stop -> move -> legs closed for 1 s (small step while still pushing forward, which
# the rules read as arm work) -> move. Values against config/estimator.yaml:
#   stop:        step 450 mm (B = 1), no force      -> raw M = 0, A = -1 (stop)
#   move:        step 450 mm, fx 12 N (PB = 1)      -> raw M = 1, A = -1 (move)
#   legs closed: step 100 mm (S = 1), fx 12 N       -> raw M = -1, A = 1 (operate_arm)
name: scenario2_legs_closed
description: >
  Moving forward with the legs apart and pushing the grip; tired of the posture, the operator
  closes the legs for 1 s while still pushing, then opens them again.
segments:
  - label: stop
    duration_s: 4.0
    intention: move
    force_n: [0.0, 0.0, 0.0]
    step_length_mm: 450.0
  - label: move
    duration_s: 8.0
    intention: move
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 450.0
  - label: legs_closed
    duration_s: 1.0
    intention: move
    misoperation: true
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 100.0
  - label: move
    duration_s: 8.0
    intention: move
    force_n: [12.0, 0.0, 0.0]
    step_length_mm: 450.0
noise:
  force_n: 0.3
  step_length_mm: 4.0
# The world for the simulated follower (lfr sim --scenario): a safe open space, a 12 x 8 m
# room. The move segments drive about 16 s at 0.2 m/s (config/motion.yaml: 0.02 m/s/N beyond
# the 2 N dead band), about 3.2 m: the front wall at x = 8 m stays beyond the 2 m range.
world:
  robot_start: {x_m: 0.0, y_m: 0.0, heading_rad: 0.0}
  walls:
    - {x0_m: -4.0, y0_m: 4.0, x1_m: 8.0, y1_m: 4.0}
    - {x0_m: -4.0, y0_m: -4.0, x1_m: 8.0, y1_m: -4.0}
    - {x0_m: 8.0, y0_m: -4.0, x1_m: 8.0, y1_m: 4.0}
    - {x0_m: -4.0, y0_m: -4.0, x1_m: -4.0, y1_m: 4.0}
