"""Clustering experiment: swarm-demo over many seeds, and the distribution of its results.

Runs `swarm-demo` once per seed and strategy (lockstep, so loaded machines give the
same answers), then prints per strategy: how many seeds ended in one cluster within the
simulated-time limit, the median and quartiles of the time to one cluster and to 90 %,
the radio messages per robot per simulated minute, and, for the failures, how many cubes
were left against the walls.  Strategy `broadcast` runs with `--common-start` (thesis 4.7).

    python benchmarks/clustering_experiment.py --seeds 10 --parallel 2  # the issue's figure
    python benchmarks/clustering_experiment.py --seeds 2 --timeout-sim 600   # a quick look
    python benchmarks/clustering_experiment.py --strategies implicit,broadcast,local,age \
        --seeds 10 --radio-loss 0.3 --radio-range 0.5      # communication, radio realism

Lockstep runs repeat exactly, so a long measurement can be spread over several sittings:
`--out DIR --resume` keeps the reports already in DIR and runs only the missing ones.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from robotics.radio import add_radio_arguments, radio_flags

STRATEGY_FLAGS = {"broadcast": ["--common-start"]}
"""Demo flags a strategy needs: broadcasting requires one starting point (thesis 4.7)."""


def run_one(strategy: str, seed: int, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    report = out / f"{strategy}-{seed}.json"
    where = (
        ["--scenario", args.scenario]
        if args.scenario
        else ["--cubes", str(args.cubes), "--arena", args.arena]
    )
    cmd = [
        sys.executable,
        "-m",
        "clustering.demo",
        "--quiet",
        "--strategy",
        strategy,
        "--seed",
        str(seed),
        "--robots",
        str(args.robots),
        *where,
        *radio_flags(args),
        *STRATEGY_FLAGS.get(strategy, []),
        "--timeout-sim",
        str(args.timeout_sim),
        "--report",
        str(report),
        "--snapshot",
        str(out / f"{strategy}-{seed}.png"),
        *(["--record", str(out / f"{strategy}-{seed}.mcap")] if args.record else []),
    ]
    if args.resume and report.exists():
        reused: dict[str, Any] = json.loads(report.read_text())
        if finished(reused, args.timeout_sim):
            return reused
    started = time.monotonic()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    if not report.exists():
        return {
            "strategy": strategy,
            "seed": seed,
            "clustered": False,
            "error": "no report",
            "wall_time_s": time.monotonic() - started,
        }
    data: dict[str, Any] = json.loads(report.read_text())
    return data


def finished(report: dict[str, Any], limit: float) -> bool:
    """Whether a report is of a whole run: one a signal cut short (a killed experiment)
    must be run again, not counted as a failure."""
    if report.get("interrupted"):
        return False
    return bool(report.get("clustered")) or report.get("sim_time_s", 0.0) >= limit - 1.0


def quartiles(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.0f}"
    q1, q2, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return f"{q2:.0f} [{q1:.0f}, {q3:.0f}]"


def summarise(strategy: str, runs: list[dict[str, Any]], limit: float) -> str:
    ok = [r for r in runs if r.get("clustered")]
    single = sorted(r["time_to_single_cluster_s"] for r in ok)
    ninety = sorted(r["time_to_90pct_s"] for r in runs if r.get("time_to_90pct_s") is not None)
    failed = [r for r in runs if not r.get("clustered")]
    walls = (
        ", ".join(
            f"seed {r['seed']}: {r.get('cubes_against_walls', '?')} cubes against walls, {r.get('clusters', '?')} clusters"
            for r in failed
        )
        or "-"
    )
    wall_s = sum(r.get("wall_time_s", 0.0) for r in runs)
    radio = [r["radio_per_robot_minute"] for r in runs if "radio_per_robot_minute" in r]
    per_minute = f"{statistics.mean(radio):.1f}" if radio else "-"
    return (
        f"{strategy:<10} {len(ok):>2}/{len(runs):<2}  {quartiles(single):>18}  {quartiles(ninety):>18}"
        f"  {per_minute:>9}  {wall_s / max(1, len(runs)):>7.0f}   failures: {walls}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--strategies", default="implicit", help="comma-separated (default implicit)")
    p.add_argument("--seeds", type=int, default=10, help="seeds 1..N (default 10)")
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument(
        "--seed-list", default=None, help="comma-separated seeds instead of --first-seed/--seeds"
    )
    p.add_argument("--robots", type=int, default=6)
    p.add_argument("--cubes", type=int, default=30)
    p.add_argument("--arena", default="2.0x2.0")
    p.add_argument("--scenario", default=None, help="a scenario file instead of --arena/--cubes")
    add_radio_arguments(p)
    p.add_argument(
        "--timeout-sim", type=float, default=3600.0, help="simulated seconds per run (default 3600)"
    )
    p.add_argument(
        "--parallel", type=int, default=1, help="runs at the same time (default 1; 2 on 2 cores)"
    )
    p.add_argument(
        "--out", default=None, help="folder for reports and snapshots (default: a temporary one)"
    )
    p.add_argument(
        "--record",
        action="store_true",
        help="record each run to an MCAP beside its report (for benchmarks/wall_cubes.py)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the reports already in --out and run only the missing ones",
    )
    args = p.parse_args(argv)
    if args.resume and not args.out:
        p.error("--resume needs --out, the folder of an earlier run")
    out = Path(args.out or tempfile.mkdtemp(prefix="swarm-experiment-"))
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, list[dict[str, Any]]] = {}
    seeds = (
        [int(seed) for seed in args.seed_list.split(",")]
        if args.seed_list
        else list(range(args.first_seed, args.first_seed + args.seeds))
    )
    # Seed by seed, so that a run stopped part-way has measured every strategy alike.
    jobs = [(strategy, seed) for seed in seeds for strategy in args.strategies.split(",")]
    # Lockstep runs repeat exactly whatever the load, so running several at once (one per
    # core) changes the wall time only.
    with ThreadPoolExecutor(max_workers=args.parallel) as pool:
        done = pool.map(lambda job: run_one(job[0], job[1], args, out), jobs)
        for (strategy, seed), r in zip(jobs, done, strict=True):
            results.setdefault(strategy, []).append(r)
            print(
                f"{strategy} seed {seed}: clustered={r.get('clustered')} "
                f"t1={r.get('time_to_single_cluster_s')} t90={r.get('time_to_90pct_s')} "
                f"largest={r.get('largest_cluster')}/{r.get('cubes')} clusters={r.get('clusters')} "
                f"walls={r.get('cubes_against_walls')} radio={r.get('radio_messages')} "
                f"wall={r.get('wall_time_s', 0):.0f}s",
                flush=True,
            )
    (out / "summary.json").write_text(json.dumps(results, indent=1))
    where = args.scenario or f"{args.cubes} cubes, {args.arena} m"
    print(
        f"\n{args.robots} robots, {where}, lockstep, limit {args.timeout_sim:.0f} s simulated, "
        f"radio loss {args.radio_loss}, latency {args.radio_latency} s, range {args.radio_range} m"
    )
    print(
        f"{'strategy':<10} {'ok':>5}  {'t one cluster (s)':>18}  {'t 90% (s)':>18}  "
        f"{'msg/rob/min':>9}  {'wall/run':>7}"
    )
    for strategy, runs in results.items():
        print(summarise(strategy, runs, args.timeout_sim))
    print(f"reports and snapshots: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
