"""The docker compose demo, for real: images built, a router, a world, 3 robots that pick
their own ids, a progress printer; then one robot container is killed and the swarm carries on.

Docker is a requirement of this test, not an option: without it the test fails with a
message, it never skips. It prefers `docker compose` (v2) and falls back to Debian's
`docker-compose` (1.29). The base image comes from deploy/build-base-image.sh (Debian
packages only: no image registry is needed) and the Python packages from the pinned wheels
of deploy/fetch-wheels.sh, so the build needs no network inside containers.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

from tests.deploy.follow import LogFollower
from world.protocol import Keys

pytestmark = [pytest.mark.slow, pytest.mark.docker, pytest.mark.timeout(1800)]

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
COMPOSE_FILE = DEPLOY / "docker-compose.yml"
BASE_IMAGE = os.environ.get("SWARM_TEST_BASE_IMAGE", "swarm-base:bookworm")
ROBOTS = 3
UP_S = 300.0
"""Wall seconds for every robot to register and the clock to move (a loaded 2-core machine)."""
AFTER_KILL_S = 120.0


def run(argv: list[str], *, env: dict[str, str] | None = None, timeout: float = 900) -> str:
    """Run a command; a failure shows its output, which is what one needs to debug it."""
    proc = subprocess.run(
        argv, env=env, cwd=REPO, capture_output=True, text=True, timeout=timeout, check=False
    )
    if proc.returncode != 0:
        pytest.fail(
            f"{' '.join(argv)} exited with {proc.returncode}\n"
            f"stdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-4000:]}"
        )
    return proc.stdout


def compose_command() -> list[str]:
    if shutil.which("docker") is None:
        pytest.fail("docker is not installed: this test runs the deploy/ compose demo for real")
    info = subprocess.run(["docker", "info"], capture_output=True, text=True, check=False)
    if info.returncode != 0:
        pytest.fail(f"the Docker engine does not answer (docker info): {info.stderr.strip()}")
    v2 = subprocess.run(["docker", "compose", "version"], capture_output=True, check=False)
    if v2.returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.fail("neither `docker compose` (v2) nor `docker-compose` (v1) is installed")


@dataclass
class Project:
    """One compose project with a unique name, and a Zenoh client through its router port."""

    compose: list[str]
    name: str
    env: dict[str, str]
    out: Path
    timings: dict[str, float] = field(default_factory=dict)
    session: zenoh.Session | None = None
    keys: Keys = field(default_factory=Keys)
    _metrics: threading.Event | None = None

    def __call__(self, *args: str, timeout: float = 900) -> str:
        cmd = [*self.compose, "-f", str(COMPOSE_FILE), "-p", self.name, *args]
        return run(cmd, env=self.env, timeout=timeout)

    def metrics_seen(self, timeout: float) -> None:
        """Until the world publishes its next metrics (it does as its clock moves), at most
        `timeout` s: the status is asked again on an event, not on a wall-clock period."""
        assert self.session is not None
        if self._metrics is None:
            seen = self._metrics = threading.Event()
            self.session.declare_subscriber(self.keys.metrics, lambda _sample: seen.set())
        self._metrics.clear()
        self._metrics.wait(max(0.0, timeout))

    def status(self) -> dict[str, Any] | None:
        assert self.session is not None
        for reply in self.session.get(self.keys.admin("status"), payload=b"{}", timeout=5.0):
            if reply.ok is not None:
                data: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
                return data
        return None

    def wait_status(
        self, what: str, ok: Callable[[dict[str, Any]], bool], timeout: float
    ) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        last: dict[str, Any] | None = None
        while time.monotonic() < deadline:
            last = self.status() or last
            if last is not None and ok(last):
                return last
            self.metrics_seen(deadline - time.monotonic())
        pytest.fail(f"{what} not within {timeout:.0f} s; last world status: {last}")


def container_logs(container: str) -> str:
    """Both streams: the robots log to stderr."""
    proc = subprocess.run(
        ["docker", "logs", container], capture_output=True, text=True, check=False, timeout=60
    )
    return proc.stdout + proc.stderr


def alive_ids(status: dict[str, Any]) -> set[int]:
    return {r["id"] for r in status["robots"] if r["status"] == "alive" and r["token"]}


@pytest.fixture
def project(tmp_path: Path) -> Iterator[Project]:
    compose = compose_command()
    t0 = time.monotonic()
    run(["bash", str(DEPLOY / "build-base-image.sh"), "--tag", BASE_IMAGE], timeout=900)
    t1 = time.monotonic()
    run(["bash", str(DEPLOY / "fetch-wheels.sh"), "--python", sys.executable], timeout=600)
    t2 = time.monotonic()
    out = tmp_path / "out"
    out.mkdir()
    env = dict(os.environ)
    env.update(
        BASE_IMAGE=BASE_IMAGE,
        SWARM_PORT="",  # any free host port: several runs and other worlds can share the host
        SWARM_OUT=str(out),
        SWARM_UID=str(os.getuid()),
        SWARM_GID=str(os.getgid()),
        SWARM_KEYS=str(tmp_path / "keys"),  # a host folder: this test logs in as operator
    )
    p = Project(compose, f"swarmtest{os.getpid()}{secrets.token_hex(3)}", env, out)
    p.timings.update(base_image_s=t1 - t0, wheels_s=t2 - t1)
    try:
        p("build", "router", timeout=1200)  # the one image every service runs
        p.timings["image_s"] = time.monotonic() - t2
        yield p
    finally:
        if p.session is not None:
            p.session.close()
        logs = subprocess.run(
            [*p.compose, "-f", str(COMPOSE_FILE), "-p", p.name, "logs", "--no-color"],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        ).stdout
        (tmp_path / "compose.log").write_text(logs)
        print(f"compose logs (tail; all in {tmp_path / 'compose.log'}):\n{logs[-6000:]}")
        print("timings:", {k: round(v, 1) for k, v in p.timings.items()})
        subprocess.run(
            [*p.compose, "-f", str(COMPOSE_FILE), "-p", p.name, "down", "-v", "--remove-orphans"],
            env=env,
            capture_output=True,
            check=False,
            timeout=300,
        )


def test_compose_swarm_carries_on_after_a_robot_container_is_killed(project: Project) -> None:
    t0 = time.monotonic()
    project("up", "-d", "--no-build", "--scale", f"robot={ROBOTS}", timeout=600)
    port = project("port", "router", "7447").strip().rsplit(":", 1)[-1]
    assert port.isdigit(), f"no host port for the router: {port!r}"
    keys = Path(project.env["SWARM_KEYS"]) / "deployment"
    stranger = zenoh.Config()  # no credentials: the router turns it away
    stranger.insert_json5("mode", '"client"')
    stranger.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    stranger.insert_json5("scouting/multicast/enabled", "false")
    stranger.insert_json5(
        "transport/link/tls/root_ca_certificate", json.dumps(str(keys / "ca.pem"))
    )
    with pytest.raises(zenoh.ZError):
        zenoh.open(stranger).close()
    conf = zenoh.Config.from_file(str(keys / "operator.json5"))  # self-contained: the CA inline
    conf.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    project.session = zenoh.open(conf)

    # Every robot registered with an id of its own, and simulated time moves.
    first = project.wait_status(
        f"{ROBOTS} robots alive", lambda s: len(alive_ids(s)) == ROBOTS, timeout=UP_S
    )
    assert alive_ids(first) == set(range(1, ROBOTS + 1)), first
    moving = project.wait_status("the clock moving", lambda s: s["t"] > first["t"] + 2, UP_S)
    project.timings["up_to_running_s"] = time.monotonic() - t0

    # Kill one robot container (SIGKILL: no goodbye) and find out which id it held.
    containers = project("ps", "-q", "robot").split()
    assert len(containers) == ROBOTS, containers
    # A robot container holds the robots' logins and the observer's, and nothing else.
    held = set(run(["docker", "exec", containers[0], "ls", "/keys/deployment"]).split())
    assert held and held <= {f"robot-{i}.json5" for i in range(1, 33)} | {"observer.json5"}, held
    victim = containers[1]
    picks = re.findall(r"robot id auto: took (\d+)", container_logs(victim))
    assert picks, "the robot container did not log its id"
    dead = int(picks[-1])
    t_kill = time.monotonic()
    run(["docker", "kill", victim])

    after = project.wait_status(
        f"robot {dead} inert",
        lambda s: any(r["id"] == dead and r["status"] == "inert" for r in s["robots"]),
        AFTER_KILL_S,
    )
    project.timings["kill_to_inert_s"] = time.monotonic() - t_kill
    survivors = set(range(1, ROBOTS + 1)) - {dead}
    assert alive_ids(after) == survivors, after

    # The others carry on: their bodies stay alive while simulated time goes on.
    later = project.wait_status(
        "the clock moving after the kill",
        lambda s: s["t"] > max(after["t"], moving["t"]) + 5,
        AFTER_KILL_S,
    )
    assert alive_ids(later) == survivors, later

    # Progress is visible from the host: the progress service's lines and the snapshot PNG
    # that the world writes into the bind-mounted folder.
    compose = [*project.compose, "-f", str(COMPOSE_FILE), "-p", project.name]
    png = project.out / "latest.png"
    with LogFollower(compose, "progress", project.env, REPO) as progress:
        progress.wait_for(f"robot_dead robot {dead}", AFTER_KILL_S, also=png.exists)
        logs = progress.text
    assert re.search(r"progress t=\s*[\d.]+s\s+robots alive \d", logs), logs[-3000:]
    assert f"robot_dead robot {dead}" in logs, logs[-3000:]
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    project.timings["test_s"] = time.monotonic() - t0
