# Tuned by: lfr tune --method paper --seeds 0-99 --trials 60 --search-seed 0 --max-follow-median 0.6 --max-follow-p90 1.2
# Tuning seeds: suppression 36.8 %, follow median 0.6 s, p90 1.0 s (trial 32 of 60; feasible: True)
# Held-out seeds 1000-1199: suppression 36.8 % (449/1220), follow median 0.6 s, p90 1.0 s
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
gain_movement: 2.33
gain_arm: 2.036
gain_risk: 0.043
history_length: 7
risk_history: paper
use_history: true
method: paper
adaptive:
  confirm_samples: 2
  burst_samples: 9
  stop_samples: 1
  depart_ratio: 0.45
  depart_floor_n: 2.0
  reference_rate: 0.5
