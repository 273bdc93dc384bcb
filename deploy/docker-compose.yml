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
# process and the router's access policy. It then hands each service its own share in a
# volume of its own: the router its certificate, key and password list, the world its
# login, the robots theirs (and the observer's, to pick a free id), the progress printer
# and viewer the operator's. Every other service is a Zenoh client that logs in over TLS;
# the router is the only way in, and it lets each process touch only its own keys.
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
  depends_on:
    keys:
      condition: service_completed_successfully

# The issuer's volume holds every credential; each service mounts only its own share of
# them, filled by the keys service, at the path the configs name (/keys/deployment).
volumes:
  keys:
  keys-router:
  keys-world:
  keys-robots:
  keys-operator:

services:
  keys:
    <<: *swarm
    depends_on: []
    # Root only to own the volumes; the credentials are then handed to the swarm user.
    user: "0:0"
    volumes:
      - "${SWARM_KEYS:-keys}:/keys"
      - "keys-router:/share/router"
      - "keys-world:/share/world"
      - "keys-robots:/share/robots"
      - "keys-operator:/share/operator"
    entrypoint: ["sh", "-c"]
    command:
      - >-
        set -e; d=/keys/deployment;
        test -f $$d/deployment.json ||
        swarm-keys init $$d --robots ${SWARM_ROBOTS:-1-32} --host router --listen tls/0.0.0.0:7447;
        cp $$d/router.json5 $$d/router.pem $$d/router.key $$d/ca.pem $$d/users.txt /share/router/;
        cp $$d/world.json5 /share/world/;
        cp $$d/robot-*.json5 $$d/observer.json5 /share/robots/;
        cp $$d/operator.json5 /share/operator/;
        chown -R swarm:swarm /keys /share; chmod 0600 /share/*/*

  router:
    <<: *swarm
    volumes:
      - "keys-router:/keys/deployment"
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
      - "keys-world:/keys/deployment"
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
    volumes:
      - "keys-robots:/keys/deployment"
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
    volumes:
      - "keys-operator:/keys/deployment"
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
    volumes:
      - "keys-operator:/keys/deployment"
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
