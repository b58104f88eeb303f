# lfr under compose: one image (lfr:dev, see Dockerfile and docs/containers.md), one Zenoh
# router, and every other service a Zenoh client of it. Docker carries no multicast between
# containers, so services connect to tcp/router:7447 explicitly (DESIGN.md §5).
# Run through scripts/compose.sh (picks `docker compose` or `docker-compose`); build the image
# first with scripts/build-image.sh (no registry here: the build arg default cannot be pulled).
#
# Profiles: sim, hardware, record, replay, viz. Core services carry no profile.
# LFR_SIM_SCENARIO names the scenario the three simulators play (config/scenarios/, default
# sim_default).
# A new service reuses the shared settings:
#   myservice:
#     <<: *lfr-service
#     command: ["python", "-m", "services.myservice"]
#     environment: {<<: *lfr-env, MYSERVICE_RATE_HZ: "5"}   # merge is shallow: re-merge env
#     profiles: [sim]

# Settings every lfr container shares, the router included.
x-lfr-base: &lfr-base
  image: ${LFR_IMAGE:-lfr:dev}
  restart: on-failure
  # tini as PID 1: forwards SIGTERM to python and reaps zombies.
  init: true
  volumes:
    - ./config:/app/config:ro

# How a service finds the bus (services/common/settings.py reads LFR_* for every service).
x-lfr-env: &lfr-env
  LFR_CONFIG_DIR: /app/config
  LFR_HEALTH_FILE: /tmp/lfr.health
  LFR_ROBOT_ID: ${LFR_ROBOT_ID:-r1}
  LFR_ZENOH__MODE: client
  LFR_ZENOH__CONNECT: '["tcp/router:7447"]'

# The gateway stands between the bus and the motors, and its STOP is the 100 ms bound: it
# weighs 4x any other container in the CPU scheduler (docker's default is 1024), so a busy
# host delays it least. The relative weight only acts when the CPUs are contended.
x-safety-cpu-shares: &safety-cpu-shares 4096

# A bus service: the base, the bus environment, and started only once the router is healthy
# (a zenoh client started before its router fails to open: connect.timeout_ms 0).
x-lfr-service: &lfr-service
  <<: *lfr-base
  environment: *lfr-env
  # Healthy while the process is up and connected to the router: the runner touches
  # $LFR_HEALTH_FILE every 2 s while it is (services/common/runner.py).
  # A shell test, not a Python one: a check runs in every container every 5 s, and a Python
  # start costs ~50 ms of CPU each time, which a starved host feels.
  healthcheck:
    test: ["CMD-SHELL", "[ $$(( $$(date +%s) - $$(stat -c %Y /tmp/lfr.health) )) -le 6 ]"]
    interval: 5s
    timeout: 3s
    retries: 3
    start_period: 30s
  depends_on:
    router:
      condition: service_healthy

services:
  router:
    <<: *lfr-base
    build:
      context: .
      args:
        BASE_IMAGE: ${LFR_BASE_IMAGE:-python:3.11-slim-bookworm}
    command: ["python", "-m", "services.router"]
    networks: [leader, follower]
    environment:
      ROUTER_CONFIG_FILE: /app/config/zenoh/router.json5
      LFR_ROBOT_ID: ${LFR_ROBOT_ID:-r1}
    ports:
      # Loopback only: the bus has no authentication yet.
      - "127.0.0.1:${LFR_ROUTER_PORT:-7447}:7447"
    healthcheck:
      # The port opens only once zenoh is listening; intervals set explicitly because the
      # defaults (30 s) would stall every dependent service's start-up.
      test: ["CMD", "bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/7447"]
      interval: 2s
      timeout: 3s
      retries: 5
      start_period: 20s

  # --- core: the estimator and the motion generator run in every profile ---------------------
  intention:
    <<: *lfr-service
    command: ["python", "-m", "services.intention"]
    networks: [leader]

  motion:
    <<: *lfr-service
    command: ["python", "-m", "services.motion"]
    networks: [leader]

  # --- sim: simulated devices behind the real interfaces, and the real drivers on them ------
  # A simulator's device port is its serial line: only its driver may reach it, as only the
  # gateway is wired to the Mega. So the simulator listens on 127.0.0.1 and the driver joins
  # its network namespace (network_mode: service:X), reaching the device on loopback and the
  # router through the simulator's networks; no other container can open the device port
  # (tests/compose/test_device_isolation.py). A driver cannot have networks of its own then.
  sim_leptrino:
    <<: *lfr-service
    command: ["python", "-m", "services.sim_leptrino"]
    networks: [leader]
    environment: {<<: *lfr-env, SIM_LEPTRINO_HOST: 127.0.0.1,
                  SIM_LEPTRINO_SCENARIO: "scenarios/${LFR_SIM_SCENARIO:-sim_default}.yaml"}
    profiles: [sim]

  sim_follower:
    <<: *lfr-service
    command: ["python", "-m", "services.sim_follower"]
    networks: [follower]
    # It stands in for the Mega, which has a core to itself: a busy host must not slow it.
    cpu_shares: *safety-cpu-shares
    # Ground truth at 100 Hz: the compose tests time the wheel stops from it.
    environment: {<<: *lfr-env, SIM_FOLLOWER_HOST: 127.0.0.1, SIM_FOLLOWER_TRUTH_HZ: "100",
                  SIM_FOLLOWER_FIRMWARE: "${LFR_SIM_FIRMWARE:-model}",
                  SIM_FOLLOWER_SCENARIO: "scenarios/${LFR_SIM_SCENARIO:-sim_default}.yaml"}
    profiles: [sim]

  leader_sensor:
    <<: *lfr-service
    command: ["python", "-m", "services.leader_sensor"]
    network_mode: "service:sim_leptrino"
    environment: {<<: *lfr-env, LEADER_SENSOR_PORT: "socket://127.0.0.1:5760"}
    depends_on: {router: {condition: service_healthy}, sim_leptrino: {condition: service_started}}
    profiles: [sim]

  vision:
    <<: *lfr-service
    command: ["python", "-m", "services.vision"]
    networks: [leader]
    environment:
      <<: *lfr-env
      VISION_SOURCE: "sim:/app/config/scenarios/${LFR_SIM_SCENARIO:-sim_default}.yaml"
    profiles: [sim]

  gateway:
    <<: *lfr-service
    command: ["python", "-m", "services.gateway"]
    network_mode: "service:sim_follower"
    cpu_shares: *safety-cpu-shares
    environment: {<<: *lfr-env, GATEWAY_PORT_URL: "socket://127.0.0.1:5770"}
    depends_on: {router: {condition: service_healthy}, sim_follower: {condition: service_started}}
    profiles: [sim]

  # --- hardware: the same drivers on the real devices (paths configurable) -----------------
  leader_sensor_hw:
    <<: *lfr-service
    command: ["python", "-m", "services.leader_sensor"]
    networks: [leader]
    environment: {<<: *lfr-env, LEADER_SENSOR_PORT: /dev/force_sensor}
    devices: ["${LFR_FORCE_SENSOR_DEVICE:-/dev/ttyACM0}:/dev/force_sensor"]
    group_add: [dialout]
    profiles: [hardware]

  vision_hw:
    <<: *lfr-service
    command: ["python", "-m", "services.vision"]
    networks: [leader]
    environment: {<<: *lfr-env, VISION_SOURCE: /dev/camera}
    devices: ["${LFR_CAMERA_DEVICE:-/dev/video0}:/dev/camera"]
    group_add: [video]
    profiles: [hardware]

  gateway_hw:
    <<: *lfr-service
    command: ["python", "-m", "services.gateway"]
    networks: [follower]
    cpu_shares: *safety-cpu-shares
    environment: {<<: *lfr-env, GATEWAY_PORT_URL: /dev/follower}
    devices: ["${LFR_FOLLOWER_DEVICE:-/dev/ttyACM1}:/dev/follower"]
    group_add: [dialout]
    profiles: [hardware]

  # --- record / replay ----------------------------------------------------------------------
  recorder:
    <<: *lfr-service
    command: ["python", "-m", "services.recorder"]
    networks: [leader]
    environment:
      <<: *lfr-env
      RECORDER_SINK__DIRECTORY: /app/recordings
      RECORDER_PROFILE: ${LFR_RECORD_PROFILE:-sim}
    volumes:
      - ./config:/app/config:ro
      - recordings:/app/recordings
    stop_grace_period: 20s
    profiles: [record]

  replay:
    <<: *lfr-service
    command: ["python", "-m", "services.replay"]
    networks: [leader]
    environment:
      <<: *lfr-env
      # Only the inputs: the live intention and motion services answer them.
      # A file on the recordings volume, or a shipped one with
      # LFR_REPLAY_DIR=/app/shipped-recordings LFR_REPLAY_FILE=scenario3_obstacle.mcap.
      REPLAY_FILE: ${LFR_REPLAY_DIR:-/app/recordings}/${LFR_REPLAY_FILE:-replay.mcap}
      REPLAY_KEYS: '["lfr/*/leader/**", "lfr/*/follower/**"]'
      REPLAY_LOOP: ${LFR_REPLAY_LOOP:-false}
    volumes:
      - ./config:/app/config:ro
      - recordings:/app/recordings
      - ./recordings:/app/shipped-recordings:ro
    restart: "no"
    profiles: [replay]

  # --- viz: the bus live in Foxglove (ws://localhost:8765; README "Live view in Foxglove") ---
  viz:
    <<: *lfr-service
    command: ["python", "-m", "services.viz"]
    networks: [leader]
    environment:
      <<: *lfr-env
      VIZ_HOST: 0.0.0.0  # inside the container; the host publishes it on loopback only
    ports:
      # Loopback only: the WebSocket server has no authentication.
      - "127.0.0.1:${LFR_VIZ_PORT:-8765}:8765"
    profiles: [viz]

# Two sides, as on the robot: the leader PC (operator devices, estimator, motion generator,
# recorder) and the follower robot (gateway and its serial device). The router sits on both,
# so every bus message between the sides crosses it, and a network cut is one
# `docker network disconnect <project>_leader <router>` (tests/compose/test_faults.py).
networks:
  leader:
  follower:

volumes:
  recordings:
