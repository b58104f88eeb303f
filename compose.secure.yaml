# The secure bus, layered on compose.yaml: TLS with mutual authentication and access control
# with default deny at the router, every service a TLS client holding only its own key.
# Meant for the hardware profile (leader PC and follower robot on a real network); it applies
# to the sim services too, which is how tests/compose/test_security.py exercises it.
#
#   sudo scripts/make-certs.sh --for-containers --router-san DNS:robot.local  # once; docs/security.md
#   COMPOSE_FILE=compose.yaml:compose.secure.yaml LFR_ROUTER_LAN_BIND=<robot's lab address> \
#     scripts/compose.sh --profile hardware up -d
#
# Env: LFR_CERTS_DIR        where make-certs.sh wrote (default ./certs); each service mounts
#                           only $LFR_CERTS_DIR/<its identity> at /run/lfr/tls.
#      LFR_ROUTER_ENDPOINT  what the clients dial (default tls/router:7447, the router container;
#                           on the leader PC: tls/<robot address>:<LFR_ROUTER_LAN_PORT>).
#      LFR_ROUTER_LAN_BIND, LFR_ROUTER_LAN_PORT  where the robot publishes the TLS port for the
#                           other host (default 127.0.0.1:7448: this host only, until the
#                           operator names the address of the interface facing the leader PC).
#                           compose.yaml keeps its own 127.0.0.1 binding, so the LAN port needs
#                           a host port of its own.
# Keys and why: config/zenoh/secure/router.json5 and client.json5. replay has no identity: it
# would publish follower/** as well as the gateway, so it stays off the secure bus.
# The sim rehearsal keeps compose.yaml's device isolation: each simulator listens on 127.0.0.1
# and its driver shares its network namespace, so the serial line is not on the network.

x-secure-env: &secure-env
  LFR_ZENOH__CONNECT: '["${LFR_ROUTER_ENDPOINT:-tls/router:7447}"]'
  LFR_ZENOH__CONFIG_FILE: /app/config/zenoh/secure/client.json5

services:
  router:
    environment:
      ROUTER_CONFIG_FILE: /app/config/zenoh/secure/router.json5
    volumes:
      - ${LFR_CERTS_DIR:-./certs}/router:/run/lfr/tls:ro
    ports:
      - "${LFR_ROUTER_LAN_BIND:-127.0.0.1}:${LFR_ROUTER_LAN_PORT:-7448}:7447"
    healthcheck:
      # A full TLS handshake with the router's own certificate (make-certs.sh gives it
      # clientAuth for this check only): healthy means the listener serves our chain and
      # accepts our client certificates, not just that the port accepts TCP.
      test:
        - CMD
        - python
        - -c
        - >-
          import socket, ssl;
          c = ssl.create_default_context(cafile="/run/lfr/tls/ca.crt");
          c.load_cert_chain("/run/lfr/tls/cert.pem", "/run/lfr/tls/key.pem");
          c.wrap_socket(socket.create_connection(("127.0.0.1", 7447), timeout=1),
          server_hostname="localhost").close()

  intention:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/intention:/run/lfr/tls:ro"]

  motion:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/motion:/run/lfr/tls:ro"]

  leader_sensor_hw:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/leader_sensor:/run/lfr/tls:ro"]

  vision_hw:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/vision:/run/lfr/tls:ro"]

  gateway_hw:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/gateway:/run/lfr/tls:ro"]

  recorder:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/recorder:/run/lfr/tls:ro"]

  viz:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/viz:/run/lfr/tls:ro"]

  # --- the sim profile on the secure bus (tests; a rehearsal of the hardware set-up) ---------
  leader_sensor:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/leader_sensor:/run/lfr/tls:ro"]

  vision:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/vision:/run/lfr/tls:ro"]

  gateway:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/gateway:/run/lfr/tls:ro"]

  sim_follower:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/sim_follower:/run/lfr/tls:ro"]

  sim_leptrino:
    environment: *secure-env
    volumes: ["${LFR_CERTS_DIR:-./certs}/sim_leptrino:/run/lfr/tls:ro"]
