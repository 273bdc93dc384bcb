"""Camera benchmark: ms per frame of the reference ray caster and of world.camera's rasterizer.

    python benchmarks/camera_bench.py               # 300 poses, a few seconds
    python benchmarks/camera_bench.py --poses 100 --seed 3

Both render the same seeded poses of one 2x2 m arena (30 cubes from `world.scenario.generate`,
6 robots spawned by `Simulation.spawn`), noise off: the rasterizer from `Simulation.scene()`,
the reference from that scene with the border as four boxes
(`tests/world/camera_reference.with_border_boxes`).  Each pose is rendered by both in turn,
after one warm-up frame each, and the wall time of every frame is summed per renderer; the
ratio of the two sums is the headline.  Only meaningful on an otherwise idle machine (the
load average is printed).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.world import camera_reference  # noqa: E402
from world import camera  # noqa: E402
from world.scenario import generate  # noqa: E402
from world.sim import Simulation  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--poses", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    sim = Simulation(generate(2.0, 2.0, 30, args.seed, 0.05))
    for rid in range(1, 7):
        sim.spawn(rid)
    scene = sim.scene()
    boxed = camera_reference.with_border_boxes(scene)
    cam = sim.model.camera
    rng = np.random.default_rng(args.seed)
    poses = [
        (rng.uniform(0.07, 1.93), rng.uniform(0.07, 1.93), rng.uniform(-math.pi, math.pi))
        for _ in range(args.poses)
    ]
    camera.render(cam, *poses[0], scene)
    camera_reference.render(cam, *poses[0], boxed)
    new = ref = 0.0
    for pose in poses:
        start = time.perf_counter()
        camera.render(cam, *pose, scene)
        middle = time.perf_counter()
        camera_reference.render(cam, *pose, boxed)
        ref += time.perf_counter() - middle
        new += middle - start
    print(f"load average {os.getloadavg()[0]:.2f}, {args.poses} poses, arena seed {args.seed}")
    print(f"reference ray caster  {1e3 * ref / args.poses:7.3f} ms/frame")
    print(f"rasterizer            {1e3 * new / args.poses:7.3f} ms/frame")
    print(f"ratio                 {ref / new:7.1f}x")


if __name__ == "__main__":
    main()
