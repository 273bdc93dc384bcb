"""Camera benchmark: ms per frame of the reference ray caster and of world.camera's rasterizer.

    python benchmarks/camera_bench.py               # 300 poses, a few seconds
    python benchmarks/camera_bench.py --poses 100 --seed 3

Both render the same seeded poses of one 2x2 m arena (30 cubes from `world.scenario.generate`,
6 robots spawned by `Simulation.spawn`), noise off: the rasterizer from `Simulation.scene()`,
the reference from that scene with the border as four boxes
(`tests/world/camera_reference.with_border_boxes`).  Each renderer draws all the poses in a
block, the two alternating for five blocks each after a warm-up frame; a figure is the median
block's wall time per frame (the best block's beside it), and the ratio of the two medians is
the headline.  (Interleaving
the two frame by frame would charge the rasterizer for the caches the ray caster's large
temporaries evict.)  Only meaningful on an otherwise idle machine (the load average is
printed).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.world import camera_reference  # noqa: E402
from world import camera  # noqa: E402
from world.model import CameraModel  # noqa: E402
from world.scenario import generate  # noqa: E402
from world.sim import Simulation  # noqa: E402

BLOCKS = 5


def block(
    render: Callable[..., np.ndarray],
    cam: CameraModel,
    poses: list[tuple[float, float, float]],
    scene: camera.Scene,
) -> float:
    """Seconds per frame to render all `poses`."""
    start = time.perf_counter()
    for pose in poses:
        render(cam, *pose, scene)
    return (time.perf_counter() - start) / len(poses)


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
    new, ref = [], []
    for _ in range(BLOCKS):
        new.append(block(camera.render, cam, poses, scene))
        ref.append(block(camera_reference.render, cam, poses, boxed))
    new_ms, ref_ms = 1e3 * statistics.median(new), 1e3 * statistics.median(ref)
    best_new, best_ref = 1e3 * min(new), 1e3 * min(ref)
    print(f"load average {os.getloadavg()[0]:.2f}, {args.poses} poses, arena seed {args.seed}")
    print(f"reference ray caster  {ref_ms:7.3f} ms/frame  (best block {best_ref:.3f})")
    print(f"rasterizer            {new_ms:7.3f} ms/frame  (best block {best_new:.3f})")
    print(f"ratio                 {ref_ms / new_ms:7.1f}x")


if __name__ == "__main__":
    main()
