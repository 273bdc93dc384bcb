"""`swarm-world` command line: parse flags, build the simulation, serve it until signalled."""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import signal
import sys

from world import checkpoint, net, scenario
from world.argtypes import arena_size, non_negative, positive
from world.errors import WorldError
from world.model import NoiseModel
from world.protocol import Keys
from world.server import WorldConfig, WorldServer
from world.sim import Simulation

PARENT_ENV = "SWARM_PARENT_PID"
"""Set by swarm-launch: the world stops when its launcher is gone, even after a kill -9."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-world",
        description="World server: pymunk arena, EyeBot sensors and drive, simulated clock, "
        "robot lifecycle, served over Eclipse Zenoh.",
    )
    p.add_argument(
        "--world", default="default", help="world name; keys are rooted at swarm/<world>/"
    )
    g = p.add_argument_group("arena")
    g.add_argument(
        "--scenario", metavar="FILE", help="scenario JSON (arena, walls, cubes, robots, noise)"
    )
    g.add_argument(
        "--arena",
        type=arena_size,
        default=(2.0, 2.0),
        metavar="WxH",
        help="arena size in metres (default 2.0x2.0)",
    )
    g.add_argument(
        "--cubes", type=int, default=30, help="number of cubes placed by seed (default 30)"
    )
    g.add_argument(
        "--seed", type=int, default=0, help="seed for cube placement, spawn poses and noise"
    )
    g.add_argument(
        "--wall-margin",
        type=non_negative,
        default=scenario.DEFAULT_WALL_MARGIN_M,
        metavar="M",
        help="keep placed cubes this far off the walls "
        f"(default {scenario.DEFAULT_WALL_MARGIN_M}; 0: cubes may touch the walls)",
    )
    g.add_argument(
        "--corner-margin",
        type=non_negative,
        default=scenario.DEFAULT_CORNER_MARGIN_M,
        metavar="M",
        help="place no cube this near two walls at once, where no robot gets behind it "
        f"(default {scenario.DEFAULT_CORNER_MARGIN_M}; 0: cubes may lie in corners)",
    )
    g.add_argument(
        "--no-noise", action="store_true", help="switch every sensor and encoder noise off"
    )
    g.add_argument("--resume", metavar="FILE", help="restart from a checkpoint file")
    c = p.add_argument_group("clock")
    c.add_argument(
        "--clock",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="lockstep: advance when every robot has finished its tick; "
        "realtime: simulated time = speed x wall time (default lockstep)",
    )
    c.add_argument(
        "--speed",
        type=positive,
        default=1.0,
        help="realtime speed factor; in lockstep, the pace of an empty world (default 1)",
    )
    c.add_argument(
        "--paused",
        action="store_true",
        help="start with the clock paused until an admin resume (swarm-ctl world resume)",
    )
    c.add_argument(
        "--straggler-timeout",
        type=positive,
        default=2.0,
        help="wall seconds a lockstep round waits for a robot before skipping it (default 2)",
    )
    c.add_argument(
        "--max-skip",
        type=positive,
        default=0.25,
        help="most simulated seconds one lockstep round may skip (default 0.25)",
    )
    c.add_argument(
        "--stop-after",
        type=positive,
        metavar="SIM_SECONDS",
        help="exit after this much simulated time",
    )
    o = p.add_argument_group("observers and admin")
    o.add_argument(
        "--truth-hz",
        type=positive,
        default=5.0,
        help="ground truth and metrics per simulated second (default 5)",
    )
    o.add_argument(
        "--checkpoint", metavar="FILE", help="checkpoint file (admin checkpoint, periodic, at exit)"
    )
    o.add_argument(
        "--out-dir",
        default=".",
        metavar="DIR",
        help="admin checkpoint and snapshot write only inside DIR, by relative name "
        "(default: the current directory)",
    )
    o.add_argument(
        "--checkpoint-every",
        type=positive,
        metavar="SIM_SECONDS",
        help="write the checkpoint this often (needs --checkpoint)",
    )
    o.add_argument(
        "--remove-dead",
        action="store_true",
        help="remove a dead robot's body instead of leaving it as an inert obstacle",
    )
    o.add_argument(
        "--snapshot-at-exit", metavar="PNG", help="write a top-down PNG when the world stops"
    )
    o.add_argument(
        "--record",
        metavar="FILE.mcap",
        help="record truth, metrics, events, LCDs and robot status to an MCAP file "
        "(replay: swarm-view --replay, swarm-replay)",
    )
    o.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    net.add_arguments(p, listen_default=(net.DEFAULT_ENDPOINT,), connect_default=())
    return p


def build_simulation(args: argparse.Namespace) -> Simulation:
    if args.resume:
        sim = checkpoint.load(args.resume)
        if args.no_noise:
            sim.scenario = sim.scenario.with_noise(NoiseModel.off())
        return sim
    if args.scenario:
        scen = scenario.load(args.scenario)
    else:
        w, h = args.arena
        scen = scenario.generate(
            w,
            h,
            args.cubes,
            args.seed,
            wall_margin=args.wall_margin,
            corner_margin=args.corner_margin,
        )
    if args.no_noise:
        scen = scen.with_noise(NoiseModel.off())
    return Simulation(scen)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s world %(levelname)s %(message)s")
    if args.checkpoint_every and not args.checkpoint:
        parser.error("--checkpoint-every needs --checkpoint FILE")
    if args.cubes < 0:
        parser.error("--cubes cannot be negative")
    if not os.path.isdir(args.out_dir):
        parser.error(f"--out-dir {args.out_dir} is not a directory")
    try:
        sim = build_simulation(args)
    except WorldError as exc:
        print(f"swarm-world: {exc}", file=sys.stderr)
        return 2
    opts = net.options_from_args(args)
    if not net.authenticated(opts):
        logging.getLogger("swarm.world").warning(
            "no credentials (--zenoh-config from swarm-keys): any process that reaches this "
            "network can drive the robots, forge the clock and call admin operations"
        )
    config = WorldConfig(
        mode=args.clock,
        speed=args.speed,
        straggler_timeout=args.straggler_timeout,
        max_skip=args.max_skip,
        truth_hz=args.truth_hz,
        links_hz=args.truth_hz,
        checkpoint_path=args.checkpoint,
        checkpoint_every=args.checkpoint_every,
        remove_dead=args.remove_dead,
        snapshot_at_exit=args.snapshot_at_exit,
        stop_after_sim=args.stop_after,
        start_paused=args.paused,
        out_dir=args.out_dir,
    )
    try:
        session = net.open_session(opts)
    except Exception as exc:
        print(f"swarm-world: cannot open the Zenoh session: {exc}", file=sys.stderr)
        return 3
    try:
        asyncio.run(serve(sim, Keys(args.world), session, config, args.record))
    finally:
        session.close()
    return 0


async def serve(
    sim: Simulation, keys: Keys, session: object, config: WorldConfig, record: str | None = None
) -> None:
    server = WorldServer(sim, keys, session, config)  # type: ignore[arg-type]
    recorder = None
    if record:
        from viewer.recording import Recorder  # only worlds that record need mcap

        recorder = Recorder(record, keys.world)
        server.taps.append(recorder.tap)
        recorder.subscribe(session, keys)  # type: ignore[arg-type]
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, server.stop)
    parent = os.environ.get(PARENT_ENV, "")
    watcher = asyncio.create_task(_watch_parent(int(parent), server)) if parent.isdigit() else None
    try:
        await server.run()
    finally:
        if watcher is not None:
            watcher.cancel()
        server.close()
        if recorder is not None:
            recorder.close()


async def _watch_parent(parent: int, server: WorldServer) -> None:
    """Launched worlds end with their launcher, as launched robots do (robotics.runtime)."""
    while os.getppid() == parent:
        await asyncio.sleep(0.5)
    logging.getLogger("swarm.world").warning("launcher %d is gone; stopping", parent)
    server.stop()


if __name__ == "__main__":
    sys.exit(main())
