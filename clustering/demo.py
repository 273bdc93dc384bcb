"""`swarm-demo`, the main job: a world and N clustering robots on this machine, no configuration.

It runs until all cubes form one cluster or the simulated-time limit passes, shows a
live progress line, and writes a JSON report and a PNG snapshot.  It is an observer:
it reads the world's metrics, which no robot ever does.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import secrets
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from clustering.strategies import STRATEGIES
from robotics.ctl import admin_patiently
from robotics.launcher import Launcher
from robotics.radio import add_radio_arguments, radio_flags
from world import net
from world.argtypes import arena_size, positive
from world.protocol import Keys, dumps
from world.scenario import load as load_scenario

log = logging.getLogger("swarm.demo")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-demo", description="Run a world and N robots until the cubes form one cluster."
    )
    p.add_argument("--robots", type=int, default=6, help="number of robots (default 6)")
    p.add_argument("--cubes", type=int, default=30, help="number of cubes (default 30)")
    p.add_argument("--seed", type=int, default=1, help="seed of the world and robots (default 1)")
    p.add_argument(
        "--arena",
        type=arena_size,
        default=(2.0, 2.0),
        metavar="WxH",
        help="arena in metres (default 2.0x2.0)",
    )
    p.add_argument(
        "--clock",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="clock mode (default lockstep)",
    )
    p.add_argument("--speed", type=positive, default=1.0, help="realtime speed factor (default 1)")
    p.add_argument(
        "--strategy",
        choices=sorted(STRATEGIES),
        default="implicit",
        help="robot strategy (default implicit)",
    )
    p.add_argument(
        "--timeout-sim",
        type=positive,
        default=3600.0,
        metavar="SECONDS",
        help="give up after this much simulated time (default 3600)",
    )
    p.add_argument("--report", metavar="FILE.json", help="write the JSON report here")
    p.add_argument("--snapshot", metavar="FILE.png", help="write a top-down PNG at the end")
    p.add_argument(
        "--snapshot-every",
        type=positive,
        metavar="SIM_SECONDS",
        help="also write FILE-<t>.png snapshots this often (needs --snapshot)",
    )
    p.add_argument(
        "--scenario", metavar="FILE", help="a scenario file instead of --arena and --cubes"
    )
    p.add_argument("--no-noise", action="store_true", help="switch sensor and encoder noise off")
    p.add_argument("--quiet", action="store_true", help="do not echo the processes' logs")
    p.add_argument(
        "--record", metavar="FILE.mcap", help="record the run (swarm-world --record) to this file"
    )
    p.add_argument("--view", action="store_true", help="also serve the browser viewer (swarm-view)")
    p.add_argument(
        "--view-port", type=int, default=8080, help="the viewer's HTTP port (default 8080)"
    )
    p.add_argument(
        "--common-start",
        action="store_true",
        help="start every robot on a grid round the arena's centre with one heading, each "
        "told its place on it, so all dead-reckoned frames coincide (strategy broadcast)",
    )
    add_radio_arguments(p.add_argument_group("radio channel model (passed to every robot)"))
    p.add_argument(
        "--robot-arg", action="append", default=[], metavar="ARG", help="extra swarm-robot argument"
    )
    p.add_argument(
        "--world-arg", action="append", default=[], metavar="ARG", help="extra swarm-world argument"
    )
    return p


@dataclass
class Progress:
    started_wall: float = field(default_factory=time.monotonic)
    metrics: dict[str, Any] = field(default_factory=dict)
    truth: dict[str, Any] = field(default_factory=dict)
    time_to_single: float | None = None
    time_to_90: float | None = None
    radio_messages: int = 0
    """Robot-to-robot messages seen on the network (a broadcast counts once)."""
    changed: asyncio.Event = field(default_factory=asyncio.Event)

    def heard_radio(self) -> None:
        self.radio_messages += 1

    def set_truth(self, truth: dict[str, Any]) -> None:
        self.truth = truth

    def update(self, m: dict[str, Any]) -> None:
        self.metrics = m
        if m.get("largest_fraction", 0) >= 0.9 and self.time_to_90 is None:
            self.time_to_90 = m["t"]
        if m.get("single_cluster") and self.time_to_single is None:
            self.time_to_single = m["t"]
        self.changed.set()


async def run(args: argparse.Namespace) -> int:
    # A world name of its own: two demos on one machine (or a test beside a demo) never
    # mix their keys, even if their Zenoh sessions ever meet.
    launcher = Launcher(echo=not args.quiet, world_name=f"demo-{secrets.token_hex(3)}")
    keys = Keys(launcher.world_name)
    w, h = args.arena
    world_args = [
        "--arena",
        f"{w}x{h}",
        "--cubes",
        str(args.cubes),
        "--seed",
        str(args.seed),
        "--clock",
        args.clock,
        "--speed",
        str(args.speed),
        "--log-level",
        "WARNING",
        # Generous: skipping a robot that was merely slow on a loaded machine would make a
        # seeded run differ from the last one; a dead robot's token goes at once anyway.
        "--straggler-timeout",
        str(STRAGGLER_TIMEOUT_S),
        "--paused",
        *(["--no-noise"] if args.no_noise else []),
        *(["--scenario", args.scenario] if args.scenario else []),
        *(["--record", str(Path(args.record).resolve())] if args.record else []),
        # Admin snapshots land only in the world's --out-dir: the snapshot's own folder.
        *(["--out-dir", str(Path(args.snapshot).resolve().parent)] if args.snapshot else []),
        *args.world_arg,
    ]
    progress = Progress()
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    session: zenoh.Session | None = None
    next_snap = args.snapshot_every or math.inf
    try:
        await launcher.start_world(world_args)
        log.warning(
            "world %r on %s; swarm-ctl joins with --world %s %s",
            launcher.world_name,
            launcher.endpoint,
            launcher.world_name,
            launcher.joining(),
        )
        if args.view:
            await launcher.spawn(
                "viewer",
                "viewer.cli",
                [
                    "--world",
                    keys.world,
                    *launcher.net_flags("operator"),
                    "--port",
                    str(args.view_port),
                ],
            )
            sys.stderr.write(f"swarm-demo: viewer at http://127.0.0.1:{args.view_port}/\n")
        session = launcher.open_session("operator")
        sub = session.declare_subscriber(
            keys.metrics,
            net.to_loop(loop, lambda s: progress.update(json.loads(s.payload.to_bytes()))),
        )
        truth_sub = session.declare_subscriber(
            keys.truth,
            net.to_loop(loop, lambda s: progress.set_truth(json.loads(s.payload.to_bytes()))),
        )
        radio_sub = session.declare_subscriber(
            keys.radio("*", "*"), net.to_loop(loop, lambda _s: progress.heard_radio())
        )
        starting = asyncio.ensure_future(_start_robots(session, keys, launcher, args))
        interrupted = asyncio.ensure_future(stop.wait())
        await asyncio.wait({starting, interrupted}, return_when=asyncio.FIRST_COMPLETED)
        interrupted.cancel()
        if not starting.done():
            starting.cancel()
            return 130
        starting.result()
        await admin_patiently(session, keys, "resume", {}, REGISTER_WAIT_S)
        while not stop.is_set():
            progress.changed.clear()
            try:
                async with asyncio.timeout(30.0):
                    await progress.changed.wait()
            except TimeoutError:
                log.warning("no metrics from the world for 30 s")
                if "world" not in launcher.alive():
                    break
                continue
            m = progress.metrics
            _print_progress(m, progress, args)
            if args.snapshot and m["t"] >= next_snap:
                await _snapshot(session, keys, _numbered(args.snapshot, m["t"]))
                next_snap += args.snapshot_every
            if m.get("single_cluster") or m["t"] >= args.timeout_sim:
                break
        sys.stderr.write("\n")
        m = progress.metrics
        if args.snapshot and session is not None:
            await _snapshot(session, keys, args.snapshot)
        sub.undeclare()
        truth_sub.undeclare()
        radio_sub.undeclare()
        sim_minutes = m.get("t", 0.0) / 60.0
        report = {
            "clustered": progress.time_to_single is not None,
            "time_to_single_cluster_s": progress.time_to_single,
            "time_to_90pct_s": progress.time_to_90,
            "sim_time_s": m.get("t", 0.0),
            "interrupted": stop.is_set(),
            "wall_time_s": time.monotonic() - progress.started_wall,
            "cubes": m.get("cubes"),
            "largest_cluster": m.get("largest"),
            "clusters": m.get("clusters"),
            "robots_started": args.robots,
            "robots_alive_end": m.get("robots_alive"),
            "strategy": args.strategy,
            "seed": args.seed,
            "clock": args.clock,
            "arena": [w, h],
            "cubes_against_walls": against_walls(progress.truth),
            "final_cubes": progress.truth.get("cubes", []),
            "radio_messages": progress.radio_messages,
            "radio_per_robot_minute": (
                progress.radio_messages / args.robots / sim_minutes if sim_minutes > 0 else 0.0
            ),
            "common_start": args.common_start,
            "radio": {
                "loss": args.radio_loss,
                "latency_s": args.radio_latency,
                "range_m": args.radio_range if math.isfinite(args.radio_range) else None,
            },
        }
        if args.report:
            Path(args.report).parent.mkdir(parents=True, exist_ok=True)
            Path(args.report).write_text(json.dumps(report, indent=1))
        print(json.dumps(report))
        return 0 if report["clustered"] else 1
    finally:
        if session is not None:
            session.close()
        await launcher.shutdown()


STRAGGLER_TIMEOUT_S = 15.0
REGISTER_WAIT_S = 120.0
"""Wall seconds a robot may take to start and register (generous: loaded machines)."""
WALL_BAND_CUBES = 1.7
"""A cube whose centre is within 1.7 edges of a wall (8.5 cm for the 5 cm cubes) counts
as against it: no robot can get behind it, and the robots leave cubes this near
(`clustering.walls.FLUSH_M`); docs/measurements.md tells why it is not 1.5 edges."""


def against_walls(truth: dict[str, Any]) -> int:
    if not truth:
        return 0
    w, h = truth["arena"]["width"], truth["arena"]["height"]
    band = WALL_BAND_CUBES * truth["cube_size"]
    return sum(1 for x, y, _ in truth["cubes"] if min(x, y, w - x, h - y) < band)


def _numbered(path: str, t: float) -> str:
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{int(t):05d}{p.suffix}"))


COMMON_START_SPACING_M = 0.20
"""Between neighbours on the common starting grid: a robot's diameter and a gap."""


def start_grid(robots: int) -> list[tuple[float, float]]:
    """Offsets from the common point of a grid of `robots`: ranks of robots side by side
    (along y), one rank behind the other (along x), all facing +x."""
    across = math.ceil(math.sqrt(robots))
    ranks = math.ceil(robots / across)
    return [
        (
            (rank - (ranks - 1) / 2) * -COMMON_START_SPACING_M,
            (side - (across - 1) / 2) * COMMON_START_SPACING_M,
        )
        for rank in range(ranks)
        for side in range(across)
    ][:robots]


def arena_of(args: argparse.Namespace) -> tuple[float, float]:
    if args.scenario:
        scen = load_scenario(args.scenario)
        return scen.width, scen.height
    w, h = args.arena
    return w, h


def robot_args(args: argparse.Namespace, index: int) -> list[str]:
    """Flags of robot `index` (0-based): strategy, seed, radio and, maybe, its start."""
    flags = [
        "--strategy",
        args.strategy,
        "--autostart",
        "--seed",
        str(args.seed),
        "--log-level",
        "WARNING",
        *radio_flags(args),
    ]
    if args.common_start:
        w, h = arena_of(args)
        dx, dy = start_grid(args.robots)[index]
        flags += [f"--pose={w / 2 + dx},{h / 2 + dy},0", f"--start-offset={dx},{dy}"]
    return [*flags, *args.robot_arg]


async def _start_robots(
    session: zenoh.Session, keys: Keys, launcher: Launcher, args: argparse.Namespace
) -> None:
    for rid in range(1, args.robots + 1):
        await launcher.start_robot(rid, robot_args(args, rid - 1))
        await _until_registered(session, keys, launcher, rid)


async def _until_registered(
    session: zenoh.Session, keys: Keys, launcher: Launcher, robot_id: int
) -> None:
    """Wait until the world holds a live body for `robot_id`.

    The world starts paused, and robots are started one at a time: bodies enter the
    physics in id order and every robot's first tick is the same, so a seeded lockstep run
    repeats itself exactly (thesis experiments, and the end-to-end test, rely on it)."""
    deadline = time.monotonic() + REGISTER_WAIT_S
    while time.monotonic() < deadline:
        if f"robot {robot_id}" not in launcher.alive():
            raise RuntimeError(f"robot {robot_id} exited before it registered")
        status = await admin_patiently(session, keys, "status", {}, REGISTER_WAIT_S)
        if any(r["id"] == robot_id and r["status"] == "alive" for r in status["robots"]):
            return
        await asyncio.sleep(0.05)
    raise RuntimeError(f"robot {robot_id} did not register within {REGISTER_WAIT_S:.0f} s")


async def _snapshot(session: zenoh.Session, keys: Keys, path: str) -> None:
    replies = await net.query(
        session,
        keys.admin("snapshot"),
        dumps({"path": Path(path).name, "overwrite": True}),
        timeout=5.0,
    )
    if not replies or replies[0].ok is None:
        log.warning("snapshot %s failed", path)


def _print_progress(m: dict[str, Any], progress: Progress, args: argparse.Namespace) -> None:
    wall = time.monotonic() - progress.started_wall
    speed = m["t"] / wall if wall > 0 else 0.0
    line = (
        f"\rt={m['t']:7.1f}s sim  x{speed:5.1f}  clusters {m['clusters']:3d}  largest "
        f"{m['largest']:3d}/{m['cubes']:<3d} ({100 * m['largest_fraction']:5.1f}%)  robots {m['robots_alive']}"
    )
    sys.stderr.write(line)
    sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.robots < 1 or args.cubes < 0:
        print(
            "swarm-demo: need at least one robot and a non-negative number of cubes",
            file=sys.stderr,
        )
        return 2
    logging.basicConfig(level="WARNING", format="%(asctime)s demo %(levelname)s %(message)s")
    try:
        return asyncio.run(run(args))
    except RuntimeError as exc:
        print(f"swarm-demo: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
