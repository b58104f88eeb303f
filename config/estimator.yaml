# Operating-intention estimator (services/intention/params.py documents every field).
# Membership peaks are this project's defaults: the paper's Figures 10-13 give no numbers.
distance_peaks_m: [0.10, 0.30, 0.50, 0.80, 1.20]    # VN N M F VF [m]
velocity_peaks_mps: [0.00, 0.10, 0.20, 0.30, 0.40]  # VSl Sl M F VF [m/s], positive closing
force_peaks_n: [-10.0, 0.0, 10.0]                   # NB ZO PB [N], each axis
step_peaks_mm: [150.0, 350.0]                       # S = 1 at or below, B = 1 at or above [mm]
gain_movement: 1.2    # G_M, equation (2)
gain_arm: 1.5         # G_A
gain_risk: 1.0        # G_R
history_length: 30    # n samples (6 s at the paper's 0.2 s period)
risk_history: paper   # or: conservative (history may raise risk, never lower it)
use_history: true
method: paper         # or: adaptive (services/intention/adaptive.py; risk_history unused)
adaptive:             # the adaptive method's parameters (samples at the 0.2 s period)
  confirm_samples: 2      # raw change with the force turned towards the new class: follow after 0.4 s
  burst_samples: 9        # raw change with the held grip pattern still applied: 1.8 s
  stop_samples: 1         # a raw stop is followed at once (stopping is always safe)
  depart_ratio: 0.45      # turned: (fx,|fz|) rotated towards the new class by > 0.45 |ref| ...
  depart_floor_n: 2.0     # ... and > 2 N ...
  noise_k: 3.0            # ... and > 3 estimated noise deviations
  reference_rate: 0.25    # per-sample weight of the held pattern's running average
  noise_rate: 0.05        # per-sample weight of the noise estimate (successive differences)
  noise_init_n: 0.5       # noise assumed before the estimate has samples [N]
  noise_min_n: 0.1        # the estimate's floor (sensor resolution) [N]
  lead_samples: 5         # feet leading the hand 1 s, then the hand following: equation (2) decides
  drift_clip: 2.0         # slow turn: each sample adds at most 2 noise deviations ...
  drift_z: 3.0            # ... and the sum must exceed 3 deviations of the sum
