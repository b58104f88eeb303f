# intention service: the live estimator. Estimator parameters live in estimator.yaml.
rate_hz: 5.0            # the paper samples every 0.2 s
input_poll_s: 0.01      # between estimates, decode arriving inputs this often [s]
max_input_age_s: 0.5    # an input older than this gives a stale stop
clock_tolerance_s: 0.05 # so does one stamped further ahead of this host's clock
estimator_file: estimator.yaml
frozen_force_after_s: null  # e.g. 0.5 on hardware: stop when the force values stay bit-identical
