# recorder service: everything under lfr/<robot_id>/ into MCAP (mcapkit/sink.py).
keys: "**"
profile: ""                      # run profile written to the metadata (sim, hardware, replay)
sink:
  directory: recordings/live
  label: lfr
  compression: zstd              # zstd | lz4 | none
  chunk_size_bytes: 1048576      # close a chunk at 1 MiB uncompressed …
  chunk_max_age_ns: 1000000000   # … or after 1 s of log time: a crash loses at most ~1 s
  rotate_size_bytes: null        # e.g. 1073741824 for 1 GiB files
  rotate_duration_ns: null       # e.g. 3600000000000 for one file per hour
