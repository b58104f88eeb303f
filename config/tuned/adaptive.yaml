# Tuned by: lfr tune --method adaptive --seeds 0-99 --trials 60 --search-seed 0 --max-follow-median 0.6 --max-follow-p90 1.2
# Tuning seeds: suppression 99.8 %, follow median 0.2 s, p90 0.4 s (trial 58 of 60; feasible: True)
# Held-out seeds 1000-1199: suppression 99.6 % (1215/1220), follow median 0.2 s, p90 0.4 s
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
  confirm_samples: 1
  burst_samples: 10
  stop_samples: 1
  depart_ratio: 0.423
  depart_floor_n: 3.133
  reference_rate: 0.568
