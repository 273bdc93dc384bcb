"""`swarm-robot`: one EyeBot as one process (thesis 5.3, CubeClustering's `main`).

The composition root: it parses the flags, builds every device once (robotics.runtime)
and runs the thesis threads as asyncio tasks in one TaskGroup: UI, the Starter that
owns the clustering tasks (SIR, Commander, Broadcaster), plus the runtime's own
registration and lockstep tasks.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import sys
from collections.abc import Awaitable, Callable
from pathlib import Path

import zenoh

from clustering.behavior import Status
from clustering.starter import Starter
from clustering.strategies import STRATEGIES
from clustering.ui import UI
from robotics.autoid import AutoId, run_with_auto_id
from robotics.errors import IdInUse, RegistrationError, ZenohUnreachable
from robotics.radio import Radio, RadioConfig, add_radio_arguments
from robotics.runtime import CONNECT_TIMEOUT_S, Devices, RobotOptions, run_robot, until_world
from robotics.simlog import SimTime
from world import net
from world.argtypes import non_negative
from world.errors import PayloadError
from world.protocol import MAX_ROBOT_ID, get_float, get_str, loads
from world.security import DeploymentError

log = logging.getLogger("swarm.robot")
EXIT_USAGE, EXIT_ZENOH, EXIT_REFUSED = 2, 3, 4


def robot_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"robot id must be an integer, not {text!r}") from None
    if not 0 <= value <= MAX_ROBOT_ID:
        raise argparse.ArgumentTypeError(f"robot id must be in 0..{MAX_ROBOT_ID}")
    return value


def robot_id_or_auto(text: str) -> int | None:
    """`auto` (None): replicas of one container pick their own ids (robotics.autoid)."""
    return None if text == "auto" else robot_id(text)


def pose(text: str) -> tuple[float, float, float]:
    try:
        x, y, th = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"pose must be X,Y,THETA_DEG, not {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise argparse.ArgumentTypeError("pose values must be finite")
    return x, y, math.radians(th)


def offset(text: str) -> tuple[float, float]:
    try:
        dx, dy = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"offset must be DX,DY, not {text!r}") from None
    if not all(math.isfinite(v) for v in (dx, dy)):
        raise argparse.ArgumentTypeError("offset values must be finite")
    return dx, dy


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-robot",
        description="One EyeBot robot process: devices over Zenoh, "
        "UI, SIR, Commander and behaviours as asyncio tasks.",
    )
    p.add_argument(
        "--id",
        type=robot_id_or_auto,
        required=True,
        metavar="N|auto",
        help=f"robot id, unique on the network (0..{MAX_ROBOT_ID}); auto: the lowest id "
        "from 1 up that no live robot holds",
    )
    p.add_argument(
        "--strategy",
        choices=sorted(STRATEGIES),
        default="wander",
        help="what the robot runs when started (default: wander, the test controller)",
    )
    p.add_argument("--world", default="default", help="world name (keys under swarm/<world>/)")
    p.add_argument(
        "--pose",
        type=pose,
        metavar="X,Y,THETA_DEG",
        help="ask the world for this start pose (default: a free random pose)",
    )
    p.add_argument(
        "--start-offset",
        type=offset,
        metavar="DX,DY",
        help="where this robot stands on the swarm's common starting grid, in metres from "
        "the common point along the common heading: its own frame then starts as every "
        "other robot's (strategy broadcast, thesis 4.7)",
    )
    p.add_argument(
        "--autostart",
        action="store_true",
        help="start clustering at once instead of waiting for KEY1",
    )
    r = p.add_argument_group("radio channel model")
    add_radio_arguments(r)
    r.add_argument(
        "--seed", type=int, default=0, help="seed of this robot's random choices and radio loss"
    )
    p.add_argument(
        "--credentials",
        type=Path,
        metavar="DIR",
        help="a swarm-keys deployment: log in as robot-<id> with DIR/robot-<id>.json5 "
        "(with --id auto, the lowest free id that has credentials)",
    )
    p.add_argument(
        "--connect-timeout",
        type=non_negative,
        default=CONNECT_TIMEOUT_S,
        help=f"seconds to keep trying to reach Zenoh at start (default {CONNECT_TIMEOUT_S:.0f})",
    )
    p.add_argument(
        "--log-level",
        default="INFO",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="logging threshold (default: INFO)",
    )
    # A client: it listens nowhere and routes nothing, so N robots cost N links, not a mesh
    # of N^2 (docs/decisions.md, "Robots are Zenoh clients").
    net.add_arguments(p, mode_default="client")
    return p


def program(
    strategy: str,
    autostart: bool,
    seed: int = 0,
    start_offset: tuple[float, float] | None = None,
) -> Callable[[Devices], Awaitable[None]]:
    """The robot's tasks, given its devices."""

    async def run(devices: Devices) -> None:
        if start_offset is not None:
            # Dead reckoning starts at (0, 0, 0) where the robot stands; the common frame
            # has its origin at the common point instead, and its heading is the robot's.
            await until_world(devices)
            await devices.drive.set_position(*start_offset, 0.0)
        status = Status(devices.robot_id, strategy)
        starter = Starter(devices, status, lambda: STRATEGIES[strategy](devices, status, seed))
        ui = UI(devices, status, starter)
        shutdown = asyncio.Event()
        sub = devices.session.declare_subscriber(
            devices.keys.ctl(devices.robot_id),
            net.to_loop(
                asyncio.get_running_loop(),
                lambda s: _on_ctl(s, shutdown, devices.radio),
            ),
        )
        if autostart:
            starter.start()
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(ui.run(), name="ui"),
                    tg.create_task(starter.run(), name="starter"),
                ]
                await shutdown.wait()
                log.info("robot %d: shutdown requested by swarm-ctl", devices.robot_id)
                for task in tasks:
                    task.cancel()
        finally:
            sub.undeclare()

    return run


def _on_ctl(sample: zenoh.Sample, shutdown: asyncio.Event, radio: Radio) -> None:
    """`shutdown`, or `radio_loss` (a chaos harness' burst of interference).  Only the
    operator may put this robot's `ctl` key (the router's access policy)."""
    try:
        msg = loads(sample.payload.to_bytes(), 1024)
        op = get_str(msg, "op", choices=("shutdown", "radio_loss"))
        if op == "shutdown":
            shutdown.set()
        else:
            radio.set_loss(get_float(msg, "loss", lo=0.0, hi=1.0))
            log.warning("robot %d: radio loss now %.3f (operator)", radio.id, radio.config.loss)
    except PayloadError as exc:
        log.warning("ignored a malformed control message: %s", exc)


def _first_leaf(exc: BaseException) -> BaseException:
    """The first real error inside (possibly nested) task-group exception groups."""
    while isinstance(exc, BaseExceptionGroup):
        exc = exc.exceptions[0]
    return exc


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    label = "auto" if args.id is None else args.id
    logging.basicConfig(
        level=args.log_level,
        format=f"%(asctime)s robot {label} t=%(sim_t)s %(levelname)s %(message)s",
    )
    for handler in logging.getLogger().handlers:
        handler.addFilter(SimTime())
    opts = RobotOptions(
        robot_id=0 if args.id is None else args.id,
        world=args.world,
        net=net.options_from_args(args),
        start_pose=args.pose,
        radio=RadioConfig(args.radio_loss, args.radio_latency, args.radio_range, args.seed),
        connect_timeout_s=args.connect_timeout,
        auto_id=AutoId() if args.id is None else None,
        credentials=args.credentials,
    )
    try:
        prog = program(args.strategy, args.autostart, args.seed, args.start_offset)
        asyncio.run(run_with_auto_id(opts, lambda o: run_robot(o, prog)))
    except Exception as exc:
        leaf = _first_leaf(exc)
        for kind, code in (
            (IdInUse, EXIT_USAGE),
            (ZenohUnreachable, EXIT_ZENOH),
            (RegistrationError, EXIT_REFUSED),
            (FileNotFoundError, EXIT_USAGE),
            (DeploymentError, EXIT_USAGE),
        ):
            if isinstance(leaf, kind):
                print(f"swarm-robot: {leaf}", file=sys.stderr)
                return code
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
