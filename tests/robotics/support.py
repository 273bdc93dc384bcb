"""Plumbing for the robot runtime tests: in-process robots, recorded child processes, /proc.

In-process robots are real `robotics.runtime.open_devices` stacks, each on its own Zenoh
session, with the runtime's registration and lockstep tasks running beside the test.
Child processes are started by a `Launcher` that also records every line they print, so
a test can wait for a log line instead of sleeping.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import shutil
import sys
import time
import uuid
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robotics.launcher import Launcher
from robotics.radio import RadioConfig
from robotics.runtime import Devices, RobotOptions, open_devices
from robotics.timer import RESOLUTION_S, Timer
from tests.helpers import RunningWorld
from world.model import NoiseModel, Scenario
from world.net import NetOptions

WAIT_S = 30.0
"""Upper bound of every wait: generous, since only a failure ever reaches it."""
REPO = Path(__file__).resolve().parents[2]
EMPTY = Scenario(noise=NoiseModel.off(), seed=3)
"""A 2 x 2 m arena with no cubes and no noise."""


def unique_world(prefix: str = "rt") -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def body(truth: dict[str, Any], robot_id: int) -> dict[str, Any] | None:
    """The ground-truth entry of one robot in an `observe/truth` message."""
    return next((r for r in truth.get("robots", []) if r["id"] == robot_id), None)


def angle_diff(a: float, b: float) -> float:
    """a - b wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a - b), math.cos(a - b))


# in-process robots -------------------------------------------------------------------------------
GRID_TRIES = 10
"""Sleeps `onto_the_grid` tries before it gives up: two, in a race-free world."""


async def onto_the_grid(timer: Timer) -> None:
    """Wake on a tick of the Timer's grid with the clock current, so a sleep of s lasts s.

    A lockstep robot with nothing due acks None, and the world may skip up to `max_skip`
    ahead before the robot has handled that tick: a sleep computed from its stale `now()`
    then wakes off the grid.  The first sleep makes the clock current; the next one lands
    on the grid, since the world does not skip past a sleeper the robot reports with its
    ack.  On a loaded machine that ack can go out before the sleeper is made (seen once in
    18 runs of the behaviour tests), and the world skips again; each further try is
    another chance, so a failure needs that race every time."""
    for _ in range(GRID_TRIES):
        await timer.sleep(0)
        ticks = timer.now() / RESOLUTION_S
        if timer.mode != "lockstep" or abs(ticks - round(ticks)) < 1e-6:
            return
    raise AssertionError(f"robot clock still off the grid at {timer.now()}")


@contextlib.asynccontextmanager
async def running_robot(
    world: RunningWorld,
    robot_id: int,
    pose: tuple[float, float, float] | None = None,
    radio: RadioConfig | None = None,
    *,
    register: bool = True,
) -> AsyncIterator[Devices]:
    """One robot's devices connected to `world`, registered, acking lockstep ticks."""
    opts = RobotOptions(
        robot_id=robot_id,
        world=world.keys.world,
        net=NetOptions(connect=(world.endpoint,)),
        start_pose=pose,
        radio=radio or RadioConfig(),
        connect_timeout_s=WAIT_S,
    )
    async with open_devices(opts) as devices:
        tasks = [
            asyncio.create_task(devices.link.keep_registered(), name=f"registration {robot_id}"),
            asyncio.create_task(devices.timer.run_lockstep(), name=f"lockstep {robot_id}"),
        ]
        try:
            if register:
                waiter = asyncio.ensure_future(devices.link.registered.wait())
                done, _ = await asyncio.wait(
                    {waiter, *tasks}, timeout=WAIT_S, return_when="FIRST_COMPLETED"
                )
                waiter.cancel()
                for task in tasks:
                    if task in done:
                        task.result()  # a registration error surfaces here
                assert waiter in done, f"robot {robot_id} did not register within {WAIT_S} s"
                async with asyncio.timeout(WAIT_S):
                    await devices.timer.started.wait()
                    if devices.timer.mode == "lockstep":
                        await onto_the_grid(devices.timer)
            yield devices
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


async def poll(predicate: Callable[[], bool], timeout: float = WAIT_S, every: float = 0.01) -> None:
    """Wait until a cheap in-process condition holds."""
    async with asyncio.timeout(timeout):
        while not predicate():
            await asyncio.sleep(every)


# child processes ---------------------------------------------------------------------------------
def executable(name: str) -> str:
    """A console script of this venv (swarm-robot, swarm-ctl, ...)."""
    here = Path(sys.executable).with_name(name)
    if here.exists():
        return str(here)
    found = shutil.which(name)
    assert found, f"{name} is not installed"
    return found


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@dataclass
class Completed:
    rc: int
    stdout: str
    stderr: str
    wall: float


async def run_cli(*argv: str, timeout: float = WAIT_S) -> Completed:
    """Run a short-lived command to completion without blocking the event loop."""
    t0 = time.monotonic()
    proc = await asyncio.create_subprocess_exec(
        *argv,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
        env=child_env(),
        cwd=REPO,
    )
    try:
        async with asyncio.timeout(timeout):
            out, err = await proc.communicate()
    except TimeoutError:
        proc.kill()
        await proc.wait()
        raise
    assert proc.returncode is not None
    return Completed(proc.returncode, out.decode(), err.decode(), time.monotonic() - t0)


@dataclass
class RecordingLauncher(Launcher):
    """A Launcher that also keeps every line its children print, by child name."""

    lines: dict[str, list[str]] = field(default_factory=dict)
    _changed: asyncio.Event = field(default_factory=asyncio.Event)

    def _env(self) -> dict[str, str]:
        env = super()._env()
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
        return env

    async def _pump(self, name: str, proc: asyncio.subprocess.Process) -> None:
        assert proc.stdout is not None
        log = self.lines.setdefault(name, [])
        async for raw in proc.stdout:
            text = raw.decode(errors="replace").rstrip("\n")
            log.append(text)
            self._changed.set()
            if self.echo:
                sys.stdout.write(f"[{name}] {text}\n")

    def mark(self, name: str) -> int:
        """Where the next line of `name` will be: pass it as `start` to `wait_line`."""
        return len(self.lines.get(name, []))

    async def wait_line(
        self, name: str, needle: str, *, start: int = 0, timeout: float = WAIT_S
    ) -> str:
        """The first line of child `name` from index `start` on that contains `needle`."""
        async with asyncio.timeout(timeout):
            while True:
                for line in self.lines.get(name, [])[start:]:
                    if needle in line:
                        return line
                self._changed.clear()
                await self._changed.wait()

    def pid(self, name: str) -> int:
        return self.children[name].process.pid


def process_gone(pid: int) -> bool:
    """True if no process (not even a zombie) has this pid."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "\nState:\tZ" in state


def processes_with(needle: str) -> list[int]:
    """Pids of live processes whose command line contains `needle` (a unique world name)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        if needle in cmdline and not process_gone(int(entry.name)):
            found.append(int(entry.name))
    return found
