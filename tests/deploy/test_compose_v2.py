"""deploy/docker-compose.yml under compose v2: `config` with no warning, then a short run.

test_compose.py runs the whole demo with whichever compose is installed, which on this
machine and its CI is Debian bookworm's docker-compose 1.29 only. Users mostly have compose
v2, so this file gets a v2 as well: `docker compose` or a v2 `docker-compose` if one is
installed, else Debian trixie's docker-compose package (the Go rewrite, a static binary
that runs as a docker CLI plugin or standalone). That package is downloaded with apt-get
using a sources list and state dirs of its own, unpacked with `dpkg-deb -x` (not
installed) into a cache folder, $SWARM_COMPOSE_V2_CACHE or
~/.cache/swarm-clustering/compose-v2, and reused from there. If no v2 can be had, the tests
fail with the reason; they never skip.

The run reuses the image swarm-clustering:latest that test_compose.py has just built (the
classic builder of 1.29 and v2's BuildKit share no layer cache, so building it again with v2
would cost minutes). It builds it as README.md says only when the image is missing.
"""

from __future__ import annotations

import functools
import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.deploy.follow import LogFollower
from tests.deploy.test_compose import BASE_IMAGE, COMPOSE_FILE, DEPLOY, REPO, run

pytestmark = [pytest.mark.slow, pytest.mark.docker, pytest.mark.timeout(900)]

IMAGE = "swarm-clustering:latest"
SUITE = "trixie"
"""The Debian release whose docker-compose package is compose v2 (bookworm's is 1.29)."""
MIRROR = os.environ.get("DEBIAN_MIRROR", "http://deb.debian.org/debian")
KEYRING = Path("/usr/share/keyrings/debian-archive-keyring.gpg")
PLUGIN = Path("usr/libexec/docker/cli-plugins/docker-compose")
ROBOTS = 2
UP_S = 180.0
"""Wall seconds for the robots to join and a progress line to say so (loaded 2-core machine)."""


def cache_dir() -> Path:
    if os.environ.get("SWARM_COMPOSE_V2_CACHE"):
        return Path(os.environ["SWARM_COMPOSE_V2_CACHE"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "swarm-clustering" / "compose-v2"


@functools.cache
def compose_version(*argv: str) -> str | None:
    """What `argv version --short` prints (1.29.2, 2.26.1-4, ...), None if it does not run.

    Cached: Debian's 1.29 is Python and takes seconds to start on a loaded machine.
    """
    if shutil.which(argv[0]) is None:
        return None
    proc = subprocess.run(
        [*argv, "version", "--short"], capture_output=True, text=True, check=False, timeout=60
    )
    return proc.stdout.strip() if proc.returncode == 0 else None


def v2_version(argv: list[str]) -> str | None:
    """The version that `argv version` reports if it is compose v2, else None."""
    version = compose_version(*argv)
    return version if version and re.match(r"v?2\.", version) else None


def fetch_compose_v2(dest: Path) -> None:
    """Unpack Debian trixie's docker-compose package into dest (apt state of its own, no install).

    Raises RuntimeError with the reason when it cannot.
    """
    for tool in ("apt-get", "dpkg-deb"):
        if shutil.which(tool) is None:
            raise RuntimeError(f"{tool} is missing: Debian's packages cannot be fetched here")
    if not KEYRING.exists():
        raise RuntimeError(f"{KEYRING} is missing (apt-get install debian-archive-keyring)")
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest.parent, prefix=".fetch-") as tmp:
        work = Path(tmp)
        for sub in ("lists/partial", "cache/archives/partial"):
            (work / sub).mkdir(parents=True)
        sources = work / "sources.list"
        sources.write_text(f"deb [signed-by={KEYRING} target=Packages] {MIRROR} {SUITE} main\n")
        apt = [
            "apt-get",
            "-q",
            f"-oDir::Etc::SourceList={sources}",
            "-oDir::Etc::SourceParts=-",
            f"-oDir::State::Lists={work / 'lists'}",
            f"-oDir::Cache={work / 'cache'}",
            "-oDir::State::status=/dev/null",  # nothing is installed: download only
            "-oAPT::Sandbox::User=root",  # only matters as root; the dirs are ours, not _apt's
            "-oAcquire::Languages=none",
        ]
        # --error-on=any: without it, update exits 0 even when it could fetch nothing.
        for step in (["update", "--error-on=any"], ["download", "docker-compose"]):
            try:
                proc = subprocess.run(
                    [*apt, *step],
                    cwd=work,
                    capture_output=True,
                    text=True,
                    check=False,
                    timeout=600,
                    stdin=subprocess.DEVNULL,
                )
            except subprocess.TimeoutExpired as exc:
                raise RuntimeError(f"apt-get {step[0]} from {MIRROR} timed out") from exc
            if proc.returncode != 0:
                raise RuntimeError(
                    f"apt-get {' '.join(step)} ({SUITE} from {MIRROR}) exited with "
                    f"{proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
                )
        debs = sorted(work.glob("docker-compose_*.deb"))
        if not debs:
            raise RuntimeError(f"apt-get download left no docker-compose .deb in {work}")
        root = work / "root"
        proc = subprocess.run(
            ["dpkg-deb", "-x", str(debs[-1]), str(root)], capture_output=True, text=True
        )
        if proc.returncode != 0:
            raise RuntimeError(f"dpkg-deb -x {debs[-1].name} failed: {proc.stderr}")
        if v2_version([str(root / PLUGIN)]) is None:
            raise RuntimeError(f"{debs[-1].name} has no compose v2 at {PLUGIN}")
        if dest.exists():  # another run got there first
            shutil.rmtree(dest, ignore_errors=True)
        root.rename(dest)


def compose_v2() -> list[str]:
    """A compose v2 command: the installed one, else the cached (and, once, fetched) package."""
    if shutil.which("docker") is None:
        pytest.fail("docker is not installed: compose v2 needs its engine")
    for argv in (["docker", "compose"], ["docker-compose"]):
        if v2_version(argv):
            return argv
    binary = cache_dir() / "root" / PLUGIN
    if v2_version([str(binary)]) is None:
        try:
            fetch_compose_v2(cache_dir() / "root")
        except (RuntimeError, OSError) as exc:
            pytest.fail(
                "no compose v2 here and it could not be fetched from Debian "
                f"(trixie's docker-compose package into {cache_dir()}): {exc}\n"
                "Install `docker compose` v2, or let this machine reach the Debian mirror "
                "($DEBIAN_MIRROR)."
            )
        compose_version.cache_clear()  # it remembers the binary as missing
    return [str(binary)]


def compose_env(out: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        BASE_IMAGE=BASE_IMAGE,
        SWARM_PORT="",  # any free host port
        SWARM_VIEW_PORT="",
        SWARM_OUT=str(out),
        SWARM_UID=str(os.getuid()),
        SWARM_GID=str(os.getgid()),
    )
    return env


def config(argv: list[str], env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*argv, "-f", str(COMPOSE_FILE), *args],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )


def test_compose_v2_and_v1_read_the_file_without_a_warning(tmp_path: Path) -> None:
    v2 = compose_v2()
    env = compose_env(tmp_path)
    for profile in ([], ["--profile", "viewer"]):
        proc = config(v2, env, *profile, "config", "--format", "json")
        assert proc.returncode == 0, proc.stderr
        # v2 warns on stderr about what it ignores or finds obsolete (a top-level `version`).
        assert not proc.stderr.strip(), f"compose v2 warns about the file: {proc.stderr}"
        services: dict[str, Any] = json.loads(proc.stdout)["services"]
        expected = {"keys", "router", "world", "robot", "progress"} | (
            {"viewer"} if profile else set()
        )
        assert set(services) == expected
        for name, service in services.items():
            # One image for all, and a build for each, or v2 would try to pull it.
            assert service["image"] == IMAGE and service["build"]["dockerfile"], name
            assert service["build"]["args"]["BASE_IMAGE"] == BASE_IMAGE, name
    # Debian's 1.29, where it is installed (test_compose.py runs the demo with it here); the
    # viewer profile takes in every service.
    if (compose_version("docker-compose") or "").startswith("1."):
        proc = config(["docker-compose"], env, "--profile", "viewer", "config", "-q")
        assert proc.returncode == 0, proc.stderr
        assert "WARN" not in proc.stderr.upper(), proc.stderr


def ensure_image(v2: list[str], env: dict[str, str]) -> None:
    """The image as test_compose.py leaves it; built the README's way when it is missing."""
    if subprocess.run(["docker", "image", "inspect", IMAGE], capture_output=True).returncode == 0:
        return
    run(["bash", str(DEPLOY / "build-base-image.sh"), "--tag", BASE_IMAGE], timeout=900)
    run(["bash", str(DEPLOY / "fetch-wheels.sh"), "--python", sys.executable], timeout=600)
    run([*v2, "-f", str(COMPOSE_FILE), "build", "router"], env=env, timeout=1200)


def states(project: str) -> dict[str, str]:
    """Container name -> state, for every container of the compose project."""
    out = run(
        [
            "docker",
            "ps",
            "-a",
            "--filter",
            f"label=com.docker.compose.project={project}",
            "--format",
            "{{.Names}} {{.State}}",
        ]
    )
    return dict(line.split(" ", 1) for line in out.splitlines() if line.strip())


@pytest.fixture
def v2_project(tmp_path: Path) -> Iterator[tuple[list[str], dict[str, str]]]:
    """A compose v2 command with -f and a unique -p, and its environment; `down` at the end."""
    v2 = compose_v2()
    out = tmp_path / "out"
    out.mkdir()
    env = compose_env(out)
    ensure_image(v2, env)
    name = f"swarmv2{os.getpid()}{secrets.token_hex(3)}"
    argv = [*v2, "-f", str(COMPOSE_FILE), "-p", name]
    try:
        yield argv, env
    finally:
        logs = subprocess.run(
            [*argv, "logs", "--no-color"], env=env, capture_output=True, text=True, check=False
        ).stdout
        print(f"compose v2 logs (tail):\n{logs[-4000:]}")
        subprocess.run(
            [*argv, "down", "-v", "--remove-orphans"],
            env=env,
            capture_output=True,
            check=False,
            timeout=300,
        )


def test_compose_v2_runs_the_demo_and_a_killed_robot_leaves_the_rest_running(
    v2_project: tuple[list[str], dict[str, str]],
) -> None:
    argv, env = v2_project
    name = argv[-1]
    timings: dict[str, float] = {}
    t0 = time.monotonic()
    run([*argv, "up", "-d", "--no-build", "--scale", f"robot={ROBOTS}"], env=env, timeout=300)
    timings["up_s"] = time.monotonic() - t0

    progress = LogFollower(argv, "progress", env, REPO)

    def progress_until(pattern: str, what: str) -> str:
        if not progress.wait_for(pattern, UP_S):
            pytest.fail(f"{what} not within {UP_S:.0f} s; progress log:\n{progress.text[-3000:]}")
        return progress.text

    progress_until(rf"progress t=\s*[\d.]+s\s+robots alive {ROBOTS} ", f"{ROBOTS} robots alive")
    timings["up_to_progress_s"] = time.monotonic() - t0

    # v2 names containers PROJECT-SERVICE-N (1.29: PROJECT_SERVICE_N); README.md relies on it.
    services = {"router", "world", "progress"}
    expected = {f"{name}-{s}-1" for s in services} | {
        f"{name}-robot-{i}" for i in range(1, ROBOTS + 1)
    }
    before = states(name)
    # The one-shot keys service has issued the credentials and exited.
    assert before.pop(f"{name}-keys-1") == "exited", before
    assert set(before) == expected and set(before.values()) == {"running"}, before

    t_kill = time.monotonic()
    run(["docker", "kill", f"{name}-robot-1"])
    progress_until(r"robot_dead robot \d", "the killed robot reported dead")
    progress_until(
        rf"progress t=\s*[\d.]+s\s+robots alive {ROBOTS - 1} inert 1 ", "the rest carrying on"
    )
    timings["kill_to_progress_s"] = time.monotonic() - t_kill
    after = states(name)
    assert after.pop(f"{name}-robot-1") == "exited", after
    assert after.pop(f"{name}-keys-1") == "exited", after
    assert set(after.values()) == {"running"}, after

    progress.close()
    t_down = time.monotonic()
    run([*argv, "down", "-v", "--remove-orphans"], env=env, timeout=300)
    timings["down_s"] = time.monotonic() - t_down
    assert states(name) == {}, "down left containers behind"
    networks = run(["docker", "network", "ls", "--format", "{{.Name}}"]).split()
    assert f"{name}_default" not in networks, "down left the network behind"
    print("compose v2 timings:", {k: round(v, 1) for k, v in timings.items()})
