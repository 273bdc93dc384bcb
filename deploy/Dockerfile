# The swarm image: every entry point (swarm-world, swarm-robot, swarm-router, swarm-ctl, ...)
# in one virtual environment. Build from the repository root:
#   docker build -f deploy/Dockerfile -t swarm-clustering .
#   docker build -f deploy/Dockerfile --build-arg BASE_IMAGE=swarm-base:bookworm -t swarm-clustering .
# BASE_IMAGE is any Debian-like image with python3 3.11 and its venv module: the public
# python:3.11-slim, or swarm-base:bookworm from deploy/build-base-image.sh where no image
# registry is reachable. Written for both the classic builder (docker-compose 1.29) and
# BuildKit.
ARG BASE_IMAGE=python:3.11-slim

# Dependencies first, in a stage of their own: the pinned wheels (deploy/wheels/, from
# deploy/fetch-wheels.sh) if there are any, else PyPI. The project is built into a wheel
# here too. Only the venv and that wheel leave this stage, so the downloaded wheels never
# weigh on the image, and a source change reinstalls nothing but the project. Few steps:
# each one is a layer commit, which is slow on a loaded machine.
FROM ${BASE_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
COPY deploy/requirements.txt deploy/wheels/ /wheels/
RUN python3 -m venv /opt/swarm \
    && if ls /wheels/*.whl >/dev/null 2>&1; then \
        export PIP_NO_INDEX=1 PIP_FIND_LINKS=/wheels; echo "installing from deploy/wheels"; \
    else echo "deploy/wheels is empty: installing from the package index"; fi \
    && /opt/swarm/bin/pip install --quiet -r /wheels/requirements.txt
COPY . /src
RUN /opt/swarm/bin/pip wheel --quiet --no-deps --no-build-isolation --wheel-dir /dist /src \
    && cp /src/deploy/zenoh-robot.json5 /dist/

FROM ${BASE_IMAGE}
ENV VIRTUAL_ENV=/opt/swarm \
    PATH=/opt/swarm/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
CMD ["swarm-world", "--help"]
COPY --from=build /opt/swarm /opt/swarm
COPY --from=build /dist /dist
# No index: every dependency is already in the venv, so one missing from
# deploy/requirements.txt fails here, loudly, instead of being fetched unpinned.
RUN pip install --quiet --no-index /dist/*.whl \
    && install -D -m 0644 /dist/zenoh-robot.json5 /etc/swarm/zenoh-robot.json5 && rm -rf /dist \
    && swarm-robot --help >/dev/null && swarm-router --help >/dev/null \
    && { command -v openssl >/dev/null || { apt-get update -qq \
        && apt-get install -y -qq --no-install-recommends openssl && rm -rf /var/lib/apt/lists/*; }; } \
    && useradd --system --user-group --home-dir /nonexistent --shell /usr/sbin/nologin swarm
USER swarm
