# replay service: republish an MCAP recording (services/replay/source.py). `lfr replay` puts its
# command line on top of this file.
file: null                       # the recording; the compose replay profile sets REPLAY_FILE
rate: 1.0                        # × real time; null = as fast as possible
loop: false
start_s: 0.0
duration_s: null
keys: []                         # patterns, * one chunk, ** any; empty = every key
target_robot_id: null            # publish under lfr/<id>/ instead of the recorded prefix
