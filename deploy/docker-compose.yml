# The swarm as containers: a Zenoh router, one world, N robots, a progress printer.
#
#   docker compose -f deploy/docker-compose.yml build router      # builds the one shared image
#   docker compose -f deploy/docker-compose.yml up --scale robot=8
#
# Works with compose v2 (`docker compose`) and with Debian's docker-compose 1.29 (spell it
# `docker-compose`), with no warning from either: there is no top-level `version` key, which
# v2 calls obsolete and 1.29 (1.27 on) does not need. tests/deploy checks both.
# Variables, all optional:
#   BASE_IMAGE         deploy/Dockerfile's base (default python:3.11-slim; swarm-base:bookworm
#                      from deploy/build-base-image.sh where no registry is reachable)
#   SWARM_PORT         host port of the router, on 127.0.0.1 (default 7447; empty: any free port)
#   SWARM_OUT          host folder for the world's PNG snapshots (default deploy/out)
#   SWARM_ADMIN_TOKEN  the world's admin credential (default swarm-demo; set your own)
#   SWARM_STRATEGY     the robots' strategy (default implicit), SWARM_SEED the world's seed
#
# Network: explicit TCP endpoints, multicast scouting off (world/net.py). Every process
# connects to the router, which outlives the world: robot-to-robot radio and liveliness go
# on while the world is down, and robots started meanwhile still find each other. Robots
# are Zenoh clients of the router, which routes their radio and sensor traffic
# (docs/protocol.md, "Network", says why); the world is a peer and also listens.

x-swarm: &swarm
  image: swarm-clustering:latest
  # Every service names the same build, because compose v2 would otherwise try to pull the
  # image for the services without one; it is built once and cached for the others.
  build:
    context: ..
    dockerfile: deploy/Dockerfile
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}
  # tini as PID 1: SIGTERM reaches the process (which stops its motors and withdraws its
  # liveliness token), and `docker compose stop` does not wait out its 10 s timeout.
  init: true
  environment:
    SWARM_ADMIN_TOKEN: ${SWARM_ADMIN_TOKEN:-swarm-demo}

services:
  router:
    <<: *swarm
    command: ["swarm-router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "127.0.0.1:${SWARM_PORT-7447}:7447"

  world:
    <<: *swarm
    depends_on: [router]
    # Root inside the container only to write into the bind-mounted folder, which Docker
    # creates as root if it is missing; set SWARM_UID/SWARM_GID to write as yourself.
    user: "${SWARM_UID:-0}:${SWARM_GID:-0}"
    volumes:
      - "${SWARM_OUT:-./out}:/out"
    command:
      - swarm-world
      - --connect=tcp/router:7447
      - --listen=tcp/0.0.0.0:7447
      - --arena=2.0x2.0
      - --cubes=30
      - --seed=${SWARM_SEED:-1}
      - --snapshot-at-exit=/out/final.png
      - --out-dir=/out

  robot:
    <<: *swarm
    depends_on: [router, world]
    # No restart policy: a killed robot stays dead (its body goes inert) and the swarm
    # carries on; `up --scale robot=N` again adds robots, which take the free ids.
    command:
      - swarm-robot
      - --id=auto
      - --strategy=${SWARM_STRATEGY:-implicit}
      - --autostart
      - --connect=tcp/router:7447
      - --mode=client
      - --connect-timeout=120

  progress:
    <<: *swarm
    depends_on: [router]
    command:
      - swarm-ctl
      - --mode=client
      - --connect=tcp/router:7447
      - watch
      - --every=10
      - --snapshot=latest.png

  # The browser viewer, only with `--profile viewer`: http://127.0.0.1:8080
  viewer:
    <<: *swarm
    profiles: [viewer]
    depends_on: [router]
    command:
      - swarm-view
      - --host=0.0.0.0
      - --port=8080
      - --mode=client
      - --connect=tcp/router:7447
    ports:
      - "127.0.0.1:${SWARM_VIEW_PORT-8080}:8080"
