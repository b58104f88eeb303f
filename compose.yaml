# lfr under compose: one image (lfr:dev, see Dockerfile and docs/containers.md), one Zenoh
# router, and every other service a Zenoh client of it. Docker carries no multicast between
# containers, so services connect to tcp/router:7447 explicitly (DESIGN.md §5).
# Run through scripts/compose.sh (picks `docker compose` or `docker-compose`); build the image
# first with scripts/build-image.sh (no registry here: the build arg default cannot be pulled).
#
# Profiles: sim, hardware, record, replay. Core services carry no profile.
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
  LFR_ROBOT_ID: ${LFR_ROBOT_ID:-r1}
  LFR_ZENOH__MODE: client
  LFR_ZENOH__CONNECT: '["tcp/router:7447"]'

# A bus service: the base, the bus environment, and started only once the router is healthy
# (a zenoh client started before its router fails to open: connect.timeout_ms 0).
x-lfr-service: &lfr-service
  <<: *lfr-base
  environment: *lfr-env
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
    environment:
      ROUTER_CONFIG_FILE: /app/config/zenoh/router.json5
      LFR_ROBOT_ID: ${LFR_ROBOT_ID:-r1}
    ports:
      # Loopback only: the bus has no authentication yet.
      - "127.0.0.1:${LFR_ROUTER_PORT:-7447}:7447"
    healthcheck:
      # The port opens only once zenoh is listening; intervals set explicitly because the
      # defaults (30 s) would stall every dependent service's start-up.
      test:
        - CMD
        - python
        - -c
        - import socket; socket.create_connection(("127.0.0.1", 7447), timeout=1).close()
      interval: 2s
      timeout: 3s
      retries: 5
      start_period: 20s

volumes:
  recordings:
