"""Physics benchmark: CPU per 10 ms step of the world's simulation core, in one process.

    python benchmarks/physics_bench.py            # 6 and 64 driving robots, 30 cubes
    python benchmarks/physics_bench.py --steps 500

For each swarm size it steps a `Simulation` of a generated arena (2 m for 6 robots, the
arena of `robot_bench.py` for more) whose robots drive curves, and prints the CPU time
per step of `Simulation.step` and of pymunk's `space.step` alone, with sleeping bodies
on (the world's setting) and off (pymunk's default) in the same run, and their ratio.
CPU time is `time.process_time`, so the figures move little with the machine's load.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from world import physics, scenario  # noqa: E402
from world.sim import DT, Simulation  # noqa: E402


def arena_side(robots: int) -> float:
    return 2.0 * max(1.0, math.sqrt(robots / 16.0))


def build(robots: int, seed: int, sleeping: bool) -> Simulation:
    side = arena_side(robots)
    sim = Simulation(scenario.generate(side, side, 30, seed, 0.05))
    if not sleeping:
        sim.arena.space.sleep_time_threshold = math.inf
    for rid in range(1, robots + 1):
        sim.spawn(rid)
        sim.record(rid).controller.set_speed(0.15, 0.4 * (-1) ** rid)
    for _ in range(200):  # let the cubes settle (and fall asleep)
        sim.step()
    return sim


def per_step_ms(sim: Simulation, steps: int) -> tuple[float, float]:
    """(Simulation.step, space.step alone) in CPU ms per 10 ms step."""
    start = time.process_time()
    for k in range(steps):
        if k % 100 == 0:
            for rid in sim.robots:
                sim.record(rid).controller.set_speed(0.15, 0.4 * (-1) ** (rid + k // 100))
        sim.step()
    whole = (time.process_time() - start) / steps
    start = time.process_time()
    for _ in range(steps * physics.SUBSTEPS):
        sim.arena.space.step(DT / physics.SUBSTEPS)
    return 1000.0 * whole, 1000.0 * (time.process_time() - start) / steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="physics_bench.py", description=__doc__.split("\n")[0])
    p.add_argument("--robots", default="6,64", help="comma-separated swarm sizes (default 6,64)")
    p.add_argument("--steps", type=int, default=2000, help="steps measured per figure")
    p.add_argument("--seed", type=int, default=2)
    args = p.parse_args(argv)
    print(f"physics benchmark: load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(
        f"{'robots':>6} {'sleeping':>8} {'step ms':>8} {'space.step ms':>13} {'ms per sim s':>12}"
    )
    for n in (int(v) for v in args.robots.split(",")):
        rows = {}
        for sleeping in (False, True):
            rows[sleeping] = per_step_ms(build(n, args.seed, sleeping), args.steps)
            whole, space = rows[sleeping]
            print(f"{n:>6} {sleeping!s:>8} {whole:>8.3f} {space:>13.3f} {whole / DT:>12.1f}")
        print(
            f"{n:>6} {'ratio':>8} {rows[True][0] / rows[False][0]:>8.2f} "
            f"{rows[True][1] / rows[False][1]:>13.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
