# viz service: the bus live in Foxglove over its WebSocket protocol (services/viz/).
# Open it in the Foxglove app: Open connection → Foxglove WebSocket → ws://localhost:8765,
# then import the layout docs/foxglove/lfr-layout.json.
host: 127.0.0.1          # loopback only: the server has no authentication (0.0.0.0 under compose)
port: 8765               # Foxglove's default
keys: "**"               # under lfr/<robot_id>/: every key, as the recorder
geometry:                # the follower as drawn (defaults: config/sim_follower.yaml's robot)
  width_m: 0.200
  depth_m: 0.250
  height_m: 0.150
  sensor_fov_deg: 25.0
  sensor_range_m: 2.0
  obstacle_height_m: 0.5
