# Two Zenoh routers in a mesh, for `python -m bench.bench_fleet --layout two-routers-compose`
# only (the stack is compose.yaml). The bench brings it up under its own project name (-p)
# through scripts/compose.sh with COMPOSE_FILE pointing here, and always takes it down (-v).
#
# Both run the project's image (LFR_IMAGE, default lfr:dev: scripts/build-image.sh) with
# config/zenoh/router.json5 mounted as in compose.yaml. router1's config is that file plus a
# connect endpoint to tcp/router0:7447 (the service name on this project's network), which
# the bench writes (bench_fleet.second_router_config) and passes in FLEET_ROUTER1_CONFIG.
# Nothing is published: the bench's native robots, recorders and probe connect to each
# container's address on the project's network, as remote clients' traffic would arrive
# (a published port reached from this host's loopback adds Docker's userland proxy).

x-router: &router
  image: ${LFR_IMAGE:-lfr:dev}
  init: true
  command: ["python", "-m", "services.router"]
  volumes:
    - ../config:/app/config:ro

services:
  router0:
    <<: *router
    environment:
      ROUTER_CONFIG_FILE: /app/config/zenoh/router.json5
      ROUTER_ROBOT_ID: fleetrouter0

  router1:
    <<: *router
    volumes:
      - ../config:/app/config:ro
      - ${FLEET_ROUTER1_CONFIG:?}:/etc/lfr/router1.json5:ro
    environment:
      ROUTER_CONFIG_FILE: /etc/lfr/router1.json5
      ROUTER_ROBOT_ID: fleetrouter1
    depends_on: [router0]
