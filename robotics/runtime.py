"""Building one robot's devices and running its tasks: the base of every robot `main`.

`open_devices` is the composition root of thesis 5.3's robot package: it connects to
Zenoh, checks that the id is free, announces the robot and builds each device exactly
once (no singletons, DESIGN.md rule 4), all inside one `AsyncExitStack` so that every
exit path stops the motors, withdraws the liveliness token and closes the session.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import AsyncExitStack, asynccontextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import zenoh

from robotics import simlog
from robotics.autoid import AutoId
from robotics.camera import Camera
from robotics.drive import Drive
from robotics.errors import RoboticsError, WorldUnavailable, ZenohUnreachable
from robotics.imagefilter import ImageFilter
from robotics.keyboard import Keyboard
from robotics.lcd import LCD
from robotics.link import WorldLink
from robotics.psds import PSDs
from robotics.radio import Radio, RadioConfig
from robotics.telemetry import Telemetry
from robotics.timer import Timer
from world.net import NetOptions, open_session
from world.protocol import Keys
from world.security import OBSERVER, Deployment

log = logging.getLogger("swarm.robot")
CONNECT_TIMEOUT_S = 30.0
"""How long a robot keeps trying to reach Zenoh at start before it exits with status 3."""
PARENT_ENV = "SWARM_PARENT_PID"


@dataclass(frozen=True)
class RobotOptions:
    robot_id: int
    world: str = "default"
    net: NetOptions = field(default_factory=NetOptions)
    start_pose: tuple[float, float, float] | None = None
    radio: RadioConfig = field(default_factory=RadioConfig)
    connect_timeout_s: float = CONNECT_TIMEOUT_S
    auto_id: AutoId | None = None
    """`--id auto`: pick the lowest free id once connected (robot_id is then ignored)."""
    credentials: Path | None = None
    """A `swarm-keys` deployment: log in as `robot-<id>` with its config (see `join`)."""


@dataclass
class Devices:
    """Everything a robot program may touch; behaviours get the devices they need from here."""

    robot_id: int
    session: zenoh.Session
    keys: Keys
    link: WorldLink
    timer: Timer
    drive: Drive
    camera: Camera
    psds: PSDs
    radio: Radio
    lcd: LCD
    keyboard: Keyboard
    image_filter: ImageFilter
    telemetry: Telemetry


async def connect(opts: NetOptions, timeout: float) -> zenoh.Session:
    """Open a session and wait until some peer or router is reached, retrying with a message."""
    deadline = time.monotonic() + timeout
    where = ", ".join(opts.connect) or "the Zenoh network"
    last_note = 0.0
    while True:
        session: zenoh.Session | None = None
        try:
            session = await asyncio.to_thread(open_session, opts)
            while time.monotonic() < deadline:
                info = session.info
                if not opts.connect or list(info.peers_zid()) or list(info.routers_zid()):
                    return session
                if time.monotonic() - last_note > 5.0:
                    log.warning("waiting for Zenoh at %s ...", where)
                    last_note = time.monotonic()
                await asyncio.sleep(0.1)
        except zenoh.ZError as exc:
            if time.monotonic() - last_note > 5.0:
                log.warning("cannot reach Zenoh at %s (%s); retrying", where, exc)
                last_note = time.monotonic()
        if session is not None:
            session.close()
        if time.monotonic() >= deadline:
            raise ZenohUnreachable(
                f"no Zenoh peer or router reachable at {where} after {timeout:.0f} s"
            )
        await asyncio.sleep(0.5)


async def join(opts: RobotOptions, keys: Keys) -> RobotOptions:
    """With credentials, the id decides the login: `--id auto` first picks a free id among
    the issued ones, looking at the tokens with the observer's login (which may list them),
    then the robot connects as `robot-<id>`.  Without, `opts` is unchanged."""
    if opts.credentials is None:
        return opts
    deployment = Deployment(opts.credentials)
    if opts.auto_id is not None:
        scout = await connect(_login(deployment.config(OBSERVER)), opts.connect_timeout_s)
        try:
            picked = await opts.auto_id.pick(scout, keys, set(deployment.robot_ids))
        finally:
            scout.close()
        opts = replace(opts, robot_id=picked)
    return replace(opts, net=_login(deployment.robot_config(opts.robot_id)))


def _login(config: Path) -> NetOptions:
    return NetOptions(config_file=str(config), mode=None)


@asynccontextmanager
async def open_devices(opts: RobotOptions) -> AsyncIterator[Devices]:
    async with AsyncExitStack() as stack:
        keys = Keys(opts.world)
        opts = await join(opts, keys)
        session = await connect(opts.net, opts.connect_timeout_s)
        stack.callback(session.close)
        if opts.auto_id is not None and opts.credentials is None:
            opts = replace(opts, robot_id=await opts.auto_id.pick(session, keys))
        link = WorldLink(session, keys, opts.robot_id, opts.start_pose)
        await link.ensure_id_free()
        link.declare()
        stack.callback(link.close)
        timer = Timer(session, link)
        timer.declare()
        stack.callback(timer.close)
        simlog.CURRENT.set(timer)
        radio = Radio(session, keys, opts.robot_id, timer, opts.radio)
        radio.declare()
        stack.callback(radio.close)
        keyboard = Keyboard(session, keys, opts.robot_id)
        keyboard.declare()
        stack.callback(keyboard.close)
        drive = Drive(link, timer)
        stack.push_async_callback(_stop_motors, drive)
        telemetry = Telemetry(session, keys, opts.robot_id, timer)
        stack.callback(telemetry.close)
        yield Devices(
            opts.robot_id,
            session,
            keys,
            link,
            timer,
            drive,
            Camera(link),
            PSDs(link),
            radio,
            LCD(session, keys, opts.robot_id, timer),
            keyboard,
            ImageFilter(),
            telemetry,
        )


async def _stop_motors(drive: Drive) -> None:
    """Last act of every robot: leave the motors stopped (best effort, the world may be gone)."""
    with contextlib.suppress(RoboticsError, asyncio.TimeoutError):
        async with asyncio.timeout(2.0):
            await drive.stop()


async def run_robot(opts: RobotOptions, program: Callable[[Devices], Awaitable[None]]) -> None:
    """Run `program` with the runtime's own tasks until it ends or SIGINT/SIGTERM arrives."""
    loop = asyncio.get_running_loop()
    main = asyncio.current_task()
    assert main is not None
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, main.cancel)
    loop.add_signal_handler(signal.SIGUSR1, _log_tasks)
    try:
        async with open_devices(opts) as devices:
            try:
                async with asyncio.TaskGroup() as tg:
                    tg.create_task(devices.link.keep_registered(), name="registration")
                    tg.create_task(devices.timer.run_lockstep(), name="lockstep")
                    if os.environ.get(PARENT_ENV):
                        tg.create_task(_watch_parent(int(os.environ[PARENT_ENV])), name="parent")
                    tg.create_task(_run_then_stop(program, devices), name="program")
            except* _ProgramFinished:
                pass
    except asyncio.CancelledError:
        robot_id = opts.auto_id.chosen if opts.auto_id is not None else opts.robot_id
        log.info("robot %s: stopping on signal", robot_id)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1):
            loop.remove_signal_handler(sig)


def _log_tasks() -> None:
    """SIGUSR1: log where every task of the robot waits (`kill -USR1 <pid>` on a stuck robot).

    Each task's chain of awaited coroutines is followed to the innermost one, which
    `Task.print_stack` does not do for a suspended task."""
    for task in asyncio.all_tasks():
        frames: list[str] = []
        coro: Any = task.get_coro()
        while coro is not None and len(frames) < 20:
            frame = getattr(coro, "cr_frame", None) or getattr(coro, "gi_frame", None)
            if frame is not None:
                frames.append(f"{frame.f_code.co_filename}:{frame.f_lineno} {frame.f_code.co_name}")
            coro = getattr(coro, "cr_await", None) or getattr(coro, "gi_yieldfrom", None)
        log.warning("task %s waits in:\n  %s", task.get_name(), "\n  ".join(frames))


class _ProgramFinished(Exception):
    """Ends the task group when the robot program returns by itself."""


async def _run_then_stop(program: Callable[[Devices], Awaitable[None]], devices: Devices) -> None:
    await program(devices)
    raise _ProgramFinished


async def _watch_parent(parent: int) -> None:
    """Launched robots end with their launcher, even if it was killed with -9."""
    while os.getppid() == parent:
        await asyncio.sleep(0.5)
    log.warning("launcher %d is gone; stopping", parent)
    raise _ProgramFinished


async def until_world(devices: Devices) -> None:
    """Wait until the world is up and this robot has a body."""
    await devices.link.world_up.wait()
    await devices.link.registered.wait()


__all__ = [
    "Devices",
    "RobotOptions",
    "WorldUnavailable",
    "open_devices",
    "run_robot",
    "until_world",
]
