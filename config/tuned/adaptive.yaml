# Tuned by: lfr tune --method adaptive --seeds 0-99 --trials 60 --search-seed 0 --max-follow-median 0.6 --max-follow-p90 1.2
# Tuning seeds: suppression 100.0 %, follow median 0.4 s, p90 0.6 s (trial 0 of 60; feasible: True)
# Held-out seeds 1000-1199: suppression 99.8 % (1217/1220), follow median 0.4 s, p90 0.6 s
distance_peaks_m:
- 0.1
- 0.3
- 0.5
- 0.8
- 1.2
velocity_peaks_mps:
- 0.0
- 0.1
- 0.2
- 0.3
- 0.4
force_peaks_n:
- -10.0
- 0.0
- 10.0
step_peaks_mm:
- 150.0
- 350.0
gain_movement: 1.2
gain_arm: 1.5
gain_risk: 1.0
history_length: 30
risk_history: paper
use_history: true
method: adaptive
adaptive:
  confirm_samples: 2
  burst_samples: 9
  stop_samples: 1
  depart_ratio: 0.45
  depart_floor_n: 2.0
  reference_rate: 0.25
  noise_k: 3.0
  noise_rate: 0.05
  noise_init_n: 0.5
  noise_min_n: 0.1
  lead_samples: 5
  drift_z: 3.0
  drift_clip: 2.0
