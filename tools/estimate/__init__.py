"""`lfr estimate` and `lfr plot`: the intention estimator over CSV files, scenarios and MCAP
recordings (sampled as the live service samples them)."""
