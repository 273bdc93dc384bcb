"""Fault figures for the README: detection and recovery times per fault kind, invariants.

Runs the chaos harness on the small arena (1.2 m, 5 cubes, lockstep) with seeded random
schedules: on one host, robot kills, robots added, hangs, world kill + resume and radio
bursts; then, with --netns (root), robots on hosts of their own with partitions as
well.  Prints the two tables of the README and writes every report to --out.

    python benchmarks/chaos_figures.py [--seeds 2] [--netns] [--out DIR]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from chaos import report, schedule
from chaos.harness import ChaosConfig, run

SMALL_ARENA = Path(__file__).parents[1] / "tests" / "clustering" / "data" / "small_arena.json"
LOCAL = {
    schedule.KILL_ROBOT: 2,
    schedule.ADD_ROBOT: 2,
    schedule.HANG_ROBOT: 2,
    schedule.KILL_WORLD: 1,
    schedule.RADIO_LOSS: 1,
}
MULTIHOST = {**LOCAL, schedule.PARTITION: 2}


async def one(seed: int, counts: dict[str, int], netns: bool) -> dict[str, Any]:
    rng = np.random.default_rng([seed, 0xC4A05])
    cfg = ChaosConfig(
        faults=schedule.random_schedule(rng, counts, (5.0, 60.0)),
        robots=4,
        scenario=str(SMALL_ARENA),
        seed=seed,
        netns=netns,
        until="faults",
        tail_sim=10.0,
        timeout_wall=600.0,
    )
    return await run(cfg)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="chaos_figures", description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=2, help="runs per setting (default 2)")
    p.add_argument("--netns", action="store_true", help="also run multi-host (needs root)")
    p.add_argument("--out", default="chaos-reports", help="folder for the JSON reports")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error("--seeds must be at least 1")
    if args.netns and os.geteuid() != 0:
        p.error("--netns needs root")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = [("one host", LOCAL, False)] + ([("netns", MULTIHOST, True)] if args.netns else [])
    reports = []
    t0 = time.monotonic()
    for label, counts, netns in settings:
        for seed in range(1, args.seeds + 1):
            rep = asyncio.run(one(seed, counts, netns))
            name = f"{label.replace(' ', '-')}-seed{seed}.json"
            (out / name).write_text(json.dumps(rep, indent=1))
            print(
                f"{label} seed {seed}: {'ok' if rep['ok'] else 'FAILED'}, "
                f"{len(rep['faults'])} faults, {rep['wall_time_s']:.0f} s",
                file=sys.stderr,
            )
            reports.append(rep)
    print(f"{len(reports)} runs, {time.monotonic() - t0:.0f} s wall, load {os.getloadavg()[0]:.1f}")
    print()
    print(report.figures_table(reports))
    print()
    print(report.invariants_table(reports))
    return 0 if all(r["ok"] for r in reports) else 1


if __name__ == "__main__":
    sys.exit(main())
