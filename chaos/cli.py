"""`swarm-chaos`: run a swarm as swarm-demo does and inject faults on a schedule.

The schedule is fixed (`--schedule FILE`) or drawn from `--seed` (`--kill N`, `--add N`,
...).  It prints a readable summary, writes the JSON report with `--report`, and exits 0
when every fault was detected and recovered from and every invariant held, 1 otherwise,
2 on bad flags or input.  `--figures R.json...` prints the README's tables from reports.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
from pathlib import Path
from typing import Any

import numpy as np

from chaos import report, schedule
from chaos.errors import ChaosError
from chaos.harness import UNTIL, ChaosConfig, run
from chaos.netns import require_root
from clustering.strategies import STRATEGIES
from world.argtypes import arena_size, fraction, positive

COUNT_FLAGS = {
    "kill": schedule.KILL_ROBOT,
    "add": schedule.ADD_ROBOT,
    "hang": schedule.HANG_ROBOT,
    "world_kills": schedule.KILL_WORLD,
    "radio_bursts": schedule.RADIO_LOSS,
    "partitions": schedule.PARTITION,
}


def count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not 0 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"{text!r} must be between 0 and 1000")
    return value


def window(text: str) -> tuple[float, float]:
    try:
        start, end = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"window must look like 10:60, not {text!r}") from None
    if not 0 <= start <= end < 1e9:
        raise argparse.ArgumentTypeError(f"window {text!r} needs 0 <= START <= END")
    return start, end


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-chaos",
        description="Run a world and N robots and inject faults (kill -9, new robots, hangs, "
        "world kill and resume, radio loss, network partitions); report detection and "
        "recovery times and the invariants.",
    )
    s = p.add_argument_group("swarm (as swarm-demo)")
    s.add_argument("--robots", type=count, default=2, help="robots at the start (default 2)")
    s.add_argument("--scenario", metavar="FILE", help="scenario file instead of --arena/--cubes")
    s.add_argument("--arena", type=arena_size, default=(2.0, 2.0), metavar="WxH")
    s.add_argument("--cubes", type=count, default=30, help="cubes placed by seed (default 30)")
    s.add_argument("--seed", type=int, default=1, help="seed of world, robots and faults")
    s.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    s.add_argument("--speed", type=positive, default=1.0, help="realtime speed factor")
    s.add_argument("--strategy", choices=sorted(STRATEGIES), default="implicit")
    s.add_argument("--no-noise", action="store_true", help="switch sensor noise off")
    s.add_argument(
        "--remove-dead",
        action="store_true",
        help="the world takes a killed robot's body out of the arena (swarm-world --remove-dead)",
    )
    s.add_argument(
        "--radio-loss", type=fraction, default=0.0, help="robots' radio loss outside bursts"
    )
    f = p.add_argument_group("faults")
    f.add_argument("--schedule", metavar="FILE", help='JSON {"faults": [{"kind","at",...}]}')
    f.add_argument("--kill", type=count, default=0, help="kill -9 of N random robots")
    f.add_argument("--add", type=count, default=0, help="N robots started mid-run")
    f.add_argument("--hang", type=count, default=0, help="N SIGSTOP/SIGCONT hangs")
    f.add_argument("--world-kills", type=count, default=0, help="N kill -9 + --resume of the world")
    f.add_argument("--radio-bursts", type=count, default=0, help="N bursts of total radio loss")
    f.add_argument("--partitions", type=count, default=0, help="N host partitions (--netns)")
    f.add_argument(
        "--window",
        type=window,
        default=(10.0, 60.0),
        metavar="START:END",
        help="simulated seconds in which random faults fire (default 10:60)",
    )
    f.add_argument(
        "--fault-timeout",
        type=positive,
        default=60.0,
        help="wall seconds to wait for a detection or recovery (default 60)",
    )
    r = p.add_argument_group("run")
    r.add_argument("--netns", action="store_true", help="hosts in network namespaces (root)")
    r.add_argument(
        "--until",
        choices=UNTIL,
        default="clustered",
        help="end when the cubes form one cluster (default) or when the faults are over",
    )
    r.add_argument(
        "--tail-sim", type=positive, default=5.0, help="with --until faults: sim s after them"
    )
    r.add_argument("--timeout-sim", type=positive, default=3600.0, metavar="SECONDS")
    r.add_argument("--timeout-wall", type=positive, default=3600.0, metavar="SECONDS")
    r.add_argument(
        "--straggler-timeout", type=positive, default=1.0, help="the world's (default 1 s)"
    )
    r.add_argument(
        "--checkpoint-every", type=positive, default=5.0, help="sim s between checkpoints"
    )
    r.add_argument("--require-clustered", action="store_true", help="exit 1 unless clustered")
    r.add_argument("--report", metavar="FILE.json", help="write the JSON report here")
    r.add_argument("--verbose", action="store_true", help="echo every process' log")
    r.add_argument("--progress", action="store_true", help="a live progress line on stderr")
    p.add_argument(
        "--figures",
        nargs="+",
        metavar="REPORT.json",
        help="print the README fault-figures tables of these reports and exit",
    )
    return p


def config_from_args(args: argparse.Namespace, parser: argparse.ArgumentParser) -> ChaosConfig:
    counts = {kind: getattr(args, flag) for flag, kind in COUNT_FLAGS.items()}
    try:
        if args.schedule:
            if any(counts.values()):
                parser.error(
                    "--schedule and the random fault counts (--kill ...) exclude each other"
                )
            faults = schedule.load(args.schedule)
        else:
            faults = schedule.random_schedule(
                np.random.default_rng([args.seed, 0xC4A05]), counts, args.window
            )
    except schedule.ScheduleError as exc:
        parser.exit(2, f"swarm-chaos: {exc}\n")
    if any(f.kind == schedule.PARTITION for f in faults) and not args.netns:
        parser.error("partitions need --netns (robot hosts in network namespaces)")
    if args.robots < 1:
        parser.error("--robots must be at least 1")
    if args.scenario and not Path(args.scenario).is_file():
        parser.error(f"scenario file {args.scenario} does not exist")
    return ChaosConfig(
        faults=faults,
        robots=args.robots,
        scenario=args.scenario,
        arena=args.arena,
        cubes=args.cubes,
        seed=args.seed,
        clock=args.clock,
        speed=args.speed,
        strategy=args.strategy,
        no_noise=args.no_noise,
        remove_dead=args.remove_dead,
        radio_loss=args.radio_loss,
        straggler_timeout=args.straggler_timeout,
        checkpoint_every=args.checkpoint_every,
        netns=args.netns,
        until=args.until,
        tail_sim=args.tail_sim,
        timeout_sim=args.timeout_sim,
        timeout_wall=args.timeout_wall,
        fault_timeout=args.fault_timeout,
        quiet=not args.verbose,
        progress=args.progress,
    )


def _figures(paths: list[str]) -> int:
    reports: list[dict[str, Any]] = []
    for path in paths:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            print(f"swarm-chaos: cannot read report {path}: {exc}", file=sys.stderr)
            return 2
        if not isinstance(data, dict) or not isinstance(data.get("faults"), list):
            print(f"swarm-chaos: {path} is not a swarm-chaos report", file=sys.stderr)
            return 2
        reports.append(data)
    print(report.figures_table(reports))
    print()
    print(report.invariants_table(reports))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.figures:
        return _figures(args.figures)
    cfg = config_from_args(args, parser)
    logging.basicConfig(level="WARNING", format="%(asctime)s chaos %(levelname)s %(message)s")
    if cfg.netns:
        try:
            require_root()
        except ChaosError as exc:
            parser.exit(2, f"swarm-chaos: {exc}\n")
    try:
        rep = asyncio.run(run(cfg))
    except ChaosError as exc:
        print(f"swarm-chaos: {exc}", file=sys.stderr)
        return 1
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(rep, indent=1))
    print(report.summary(rep))
    failed = not rep["ok"] or (args.require_clustered and not rep["clustered"])
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
