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
#   SWARM_KEYS         where the deployment's credentials live (default: the named volume
#                      `keys`; a host folder to use them from outside, e.g. swarm-ctl)
#   SWARM_ROBOTS       robot ids the keys service issues on first start (default 1-32)
#   SWARM_STRATEGY     the robots' strategy (default implicit), SWARM_SEED the world's seed
#
# Security (docs/protocol.md, "Security"): the one-shot `keys` service runs swarm-keys on
# first start, into the `keys` volume: a CA, the router's TLS certificate, a password per
# process and the router's access policy. Every other service is a Zenoh client that logs
# in with its own credentials over TLS; the router is the only way in, and it lets each
# process touch only its own keys. Robots with --id auto take the lowest free issued id.
#
# Network: explicit endpoints, multicast scouting off (world/net.py). Every process
# connects to the router, which outlives the world: robot-to-robot radio and liveliness go
# on while the world is down, and robots started meanwhile still find each other.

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
  volumes:
    - "${SWARM_KEYS:-keys}:/keys"
  depends_on:
    keys:
      condition: service_completed_successfully

volumes:
  keys:

services:
  keys:
    <<: *swarm
    depends_on: []
    # Root only to own the volume; the credentials are then handed to the swarm user.
    user: "0:0"
    entrypoint: ["sh", "-c"]
    command:
      - >-
        test -f /keys/deployment/deployment.json ||
        { swarm-keys init /keys/deployment --robots ${SWARM_ROBOTS:-1-32} --host router
        --listen tls/0.0.0.0:7447 && chown -R swarm:swarm /keys; }

  router:
    <<: *swarm
    command: ["swarm-router", "--zenoh-config", "/keys/deployment/router.json5"]
    ports:
      - "127.0.0.1:${SWARM_PORT-7447}:7447"

  world:
    <<: *swarm
    depends_on:
      keys:
        condition: service_completed_successfully
      router:
        condition: service_started
    # Root inside the container only to write into the bind-mounted folder, which Docker
    # creates as root if it is missing; set SWARM_UID/SWARM_GID to write as yourself.
    user: "${SWARM_UID:-0}:${SWARM_GID:-0}"
    volumes:
      - "${SWARM_KEYS:-keys}:/keys"
      - "${SWARM_OUT:-./out}:/out"
    command:
      - swarm-world
      - --zenoh-config=/keys/deployment/world.json5
      - --arena=2.0x2.0
      - --cubes=30
      - --seed=${SWARM_SEED:-1}
      - --snapshot-at-exit=/out/final.png
      - --out-dir=/out

  robot:
    <<: *swarm
    depends_on:
      keys:
        condition: service_completed_successfully
      router:
        condition: service_started
    # No restart policy: a killed robot stays dead (its body goes inert) and the swarm
    # carries on; `up --scale robot=N` again adds robots, which take the free ids.
    command:
      - swarm-robot
      - --id=auto
      - --strategy=${SWARM_STRATEGY:-implicit}
      - --autostart
      - --credentials=/keys/deployment
      - --connect-timeout=120

  progress:
    <<: *swarm
    depends_on:
      keys:
        condition: service_completed_successfully
      router:
        condition: service_started
    command:
      - swarm-ctl
      - --zenoh-config=/keys/deployment/operator.json5
      - watch
      - --every=10
      - --snapshot=latest.png

  # The browser viewer, only with `--profile viewer`: http://127.0.0.1:8080
  viewer:
    <<: *swarm
    profiles: [viewer]
    depends_on:
      keys:
        condition: service_completed_successfully
      router:
        condition: service_started
    command:
      - swarm-view
      - --host=0.0.0.0
      - --port=8080
      - --zenoh-config=/keys/deployment/operator.json5
    ports:
      - "127.0.0.1:${SWARM_VIEW_PORT-8080}:8080"
