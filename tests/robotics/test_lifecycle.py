"""Robot and world processes dying and coming back: kill -9 and resume, SIGTERM, teardown.

Every test here starts real `swarm-world` and `swarm-robot` processes (through the
Launcher, secure by default: TLS, a password per process and the router's access policy)
and watches them from outside, as the operator: ground truth and admin status over Zenoh,
log lines, and /proc.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import shutil
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import Watch, ask_json, free_port
from tests.robotics.support import (
    WAIT_S,
    RecordingLauncher,
    body,
    child_env,
    executable,
    poll,
    process_gone,
    processes_with,
)
from world.protocol import Keys
from world.sim import ALIVE, INERT

pytestmark = pytest.mark.slow
WORLD_ARGS = ["--no-noise", "--cubes", "0", "--seed", "1"]


def moved(a: dict[str, Any] | None, b: dict[str, Any] | None, by: float = 0.01) -> bool:
    if a is None or b is None:
        return False
    (x0, y0, _), (x1, y1, _) = a["pose"], b["pose"]
    return math.hypot(x1 - x0, y1 - y0) > by


async def wait_moving(truth: Watch, robot_id: int, start: int = 0) -> dict[str, Any]:
    """A truth message (from index `start` on) in which the live body of `robot_id` has moved
    since it first showed alive."""
    first = await truth.wait_for(
        lambda m: (body(m, robot_id) or {}).get("status") == ALIVE, start=start
    )
    start = truth.messages.index(first)
    return await truth.wait_for(
        lambda m: (
            (body(m, robot_id) or {}).get("status") == ALIVE
            and moved(body(first, robot_id), body(m, robot_id))
        ),
        start=start,
        timeout=WAIT_S,
    )


async def status_of(session: Any, keys: Keys, robot_id: int) -> dict[str, Any] | None:
    status = await ask_json(session, keys.admin("status"))
    return next((r for r in status["robots"] if r["id"] == robot_id), None)


def checkpointed_robot(path: Path, robot_id: int) -> dict[str, Any] | None:
    with contextlib.suppress(FileNotFoundError, json.JSONDecodeError):
        saved = json.loads(path.read_text())
        return next((r for r in saved["robots"] if r["id"] == robot_id), None)
    return None


async def test_world_killed_and_resumed_robot_reclaims_its_body(
    launcher: RecordingLauncher, tmp_path: Path
) -> None:
    ck = tmp_path / "world.json"
    keys = Keys(launcher.world_name)
    await launcher.start_world([*WORLD_ARGS, "--checkpoint", str(ck), "--checkpoint-every", "1"])
    await launcher.start_robot(1, ["--autostart", "--pose", "1.0,1.0,0"])
    robot_pid = launcher.pid("robot 1")
    c = launcher.open_session("operator")
    try:
        truth = Watch(c, keys.truth)
        await wait_moving(truth, 1)
        await poll(lambda: checkpointed_robot(ck, 1) is not None, every=0.05)

        mark = launcher.mark("robot 1")
        launcher.signal("world", signal.SIGKILL)
        assert await launcher.wait("world") == -signal.SIGKILL
        await launcher.wait_line("robot 1", "world went away; pausing", start=mark)
        saved = checkpointed_robot(ck, 1)
        assert saved is not None and saved["status"] == ALIVE
        assert launcher.children["robot 1"].process.returncode is None, "the robot lives on"

        world_mark, truth_mark = launcher.mark("world"), len(truth.messages)
        await launcher.start_world(["--resume", str(ck), "--no-noise"])
        await launcher.wait_line("world", "robot 1: robot reclaimed", start=world_mark)
        await launcher.wait_line("robot 1", "registered with the world", start=mark)
        async with asyncio.timeout(WAIT_S):
            while (await status_of(c, keys, 1) or {}).get("status") != ALIVE:
                await asyncio.sleep(0.05)
        assert await status_of(c, keys, 1) == {"id": 1, "status": ALIVE, "token": True}
        status = await ask_json(c, keys.admin("status"))
        assert [r["id"] for r in status["robots"]] == [1], "the same body, no second one"
        assert status["t"] >= 1.0, "the world went on from its checkpoint"
        # The body moves again, driven by the same process.
        await wait_moving(truth, 1, start=truth_mark)
        assert launcher.children["robot 1"].process.returncode is None
        assert launcher.pid("robot 1") == robot_pid
        assert not any("Traceback" in line for line in launcher.lines["robot 1"])
        taken = [ln for ln in launcher.lines["world"][world_mark:] if "taken over" in ln]
        assert not taken, taken
    finally:
        c.close()


async def test_sigterm_stops_a_driving_robot_and_shutdown_leaves_no_child(
    launcher: RecordingLauncher,
) -> None:
    keys = Keys(launcher.world_name)
    await launcher.start_world(WORLD_ARGS)
    await launcher.start_robot(1, ["--autostart", "--pose", "0.6,1.0,0"])
    await launcher.start_robot(2, ["--pose", "1.6,1.6,0"])  # stays stopped: time keeps going
    c = launcher.open_session("operator")
    try:
        truth = Watch(c, keys.truth)
        await truth.wait_for(lambda m: (body(m, 2) or {}).get("status") == ALIVE)
        await wait_moving(truth, 1)
        pid = launcher.pid("robot 1")

        t0 = time.monotonic()
        launcher.signal("robot 1", signal.SIGTERM)
        rc = await launcher.wait("robot 1", timeout=WAIT_S)
        assert rc == 0, launcher.lines["robot 1"][-10:]
        assert time.monotonic() - t0 < 5.0
        await launcher.wait_line("robot 1", "stopping on signal")

        inert = await truth.wait_for(lambda m: (body(m, 1) or {}).get("status") == INERT)
        start = truth.messages.index(inert)
        later = await truth.wait_for(lambda m: m["t"] >= inert["t"] + 1.0, start=start)
        for msg in truth.messages[start : truth.messages.index(later) + 1]:
            b = body(msg, 1)
            assert b is not None and b["status"] == INERT
            assert b["pose"] == pytest.approx(body(inert, 1)["pose"], abs=1e-6), "body at rest"
        assert await status_of(c, keys, 1) == {"id": 1, "status": INERT, "token": False}
        assert process_gone(pid)
        assert not processes_with(f"--id 1 --world {launcher.world_name}")

        pids = [child.process.pid for child in launcher.children.values()]
        assert launcher.secure and launcher.deployment is not None
        deployment = launcher.deployment.root
        launched = processes_with(str(deployment))
        assert sorted(launched) == sorted(
            launcher.children[n].process.pid for n in launcher.alive()
        )
        await launcher.shutdown()
        assert not launcher.alive()
        for p in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(p, 0)
        assert not processes_with(launcher.world_name), "no orphan of this swarm"
        assert not processes_with(str(deployment)), "not even the router"
        assert not deployment.exists(), "its credentials are deleted"
    finally:
        c.close()


async def test_killed_launcher_leaves_no_orphan(tmp_path: Path) -> None:
    """swarm-launch killed with -9: its router, world and robots notice and exit by themselves.

    Its children are told by the deployment it issued: it makes that directory under
    $TMPDIR, and every child gets `--zenoh-config <deployment>/<user>.json5`."""
    port = free_port()
    where = str(tmp_path.resolve())
    env = {**child_env(), "TMPDIR": where}
    proc = await asyncio.create_subprocess_exec(
        executable("swarm-launch"),
        "--robots",
        "2",
        "--port",
        str(port),
        "--world-arg=--cubes=0",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.STDOUT,
        env=env,
    )
    lines: list[str] = []

    async def pump() -> None:
        assert proc.stdout is not None
        async for raw in proc.stdout:
            lines.append(raw.decode(errors="replace"))

    reader = asyncio.create_task(pump())
    try:
        await poll(lambda: sum("registered with the world" in ln for ln in lines) >= 2, every=0.05)
        children = processes_with(where)
        assert len(children) == 4, children  # the router, the world and two robots
        deployments = list(tmp_path.glob("swarm-keys-*/deployment"))
        assert len(deployments) == 1, "a secure launch, with a deployment of its own"
        for pid in children:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            assert b"--zenoh-config" in cmdline and b"--connect" not in cmdline, cmdline
        proc.kill()
        await proc.wait()
        await poll(lambda: not processes_with(where), timeout=15.0, every=0.05)
    finally:
        for pid in processes_with(where):  # only ever our own children
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        async with asyncio.timeout(WAIT_S):
            await reader
        for deployment in tmp_path.glob("swarm-keys-*"):  # a killed launcher cannot delete it
            shutil.rmtree(deployment, ignore_errors=True)
