"""Image recognition benchmark: CPU per camera frame, reference forms against the package's.

    python benchmarks/vision_bench.py                  # 300 frames, 5 rounds, under a minute
    python benchmarks/vision_bench.py --frames 100 --rounds 3

Frames are rendered with camera noise in a generated 2x2 m arena of 30 cubes (seed 1), by
six robots at seeded poses, half of them near a cube (`tests/clustering/arena_frames.py`).
Three pipelines are timed, each as its callers run it:

  sir     what `SIR.look` does with every frame: the robots in view and the cube sighting.
  wall    a Pusher checking the wall behind a cube (`_wall_behind`): wall feet and robots.
  scan    `scan_density`, per frame of its three: wall feet of each, density of all three.

``reference`` runs the per-row and per-column forms of `tests/clustering/vision_reference.py`
on the RGB frames, each detector converting the frame to hues for itself;
``package`` converts each frame once (`HueImage.of`) and runs the detectors on that.  Both
give identical results (`tests/clustering/test_vision_equivalence.py`).  Rounds alternate
the two over all frames; the figure is the least over the rounds of the CPU time
(`time.process_time`) per frame, which on a shared machine is the least disturbed one.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clustering.bodies import robots_seen_in  # noqa: E402
from clustering.vision import HueImage, default_tables, density_in, detect_cube_in  # noqa: E402
from clustering.walls import wall_feet_in  # noqa: E402
from robotics.imagefilter import ImageFilter  # noqa: E402
from tests.clustering import vision_reference as ref  # noqa: E402
from tests.clustering.arena_frames import arena_frames  # noqa: E402

TABLES = default_tables()
FILTER = ImageFilter()
HEADINGS = (-20.0, 0.0, 20.0)
Frames = Sequence[npt.NDArray[np.uint8]]


def sir_reference(frames: Frames) -> None:
    for rgb in frames:
        ref.robots_seen(rgb, TABLES, FILTER)
        ref.detect_cube(rgb, TABLES, FILTER)


def sir_package(frames: Frames) -> None:
    for rgb in frames:
        image = HueImage.of(rgb, TABLES, FILTER)
        robots_seen_in(image, TABLES)
        detect_cube_in(image, TABLES)


def wall_reference(frames: Frames) -> None:
    for rgb in frames:
        ref.wall_feet(rgb, TABLES, FILTER)
        ref.robots_seen(rgb, TABLES, FILTER)


def wall_package(frames: Frames) -> None:
    for rgb in frames:
        image = HueImage.of(rgb, TABLES, FILTER)
        wall_feet_in(image, TABLES)
        robots_seen_in(image, TABLES)


def scan_reference(frames: Frames) -> None:
    for k in range(0, len(frames) - 2, 3):
        three = frames[k : k + 3]
        for rgb in three:
            ref.wall_feet(rgb, TABLES, FILTER)
        ref.density(three, TABLES, FILTER, HEADINGS)


def scan_package(frames: Frames) -> None:
    for k in range(0, len(frames) - 2, 3):
        three = [HueImage.of(rgb, TABLES, FILTER) for rgb in frames[k : k + 3]]
        for image in three:
            wall_feet_in(image, TABLES)
        density_in(three, TABLES, HEADINGS)


PIPELINES: dict[str, tuple[Callable[[Frames], None], Callable[[Frames], None]]] = {
    "sir": (sir_reference, sir_package),
    "wall": (wall_reference, wall_package),
    "scan": (scan_reference, scan_package),
}


def ms_per_frame(run: Callable[[Frames], None], frames: Frames) -> float:
    start = time.process_time()
    run(frames)
    return (time.process_time() - start) * 1e3 / len(frames)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--frames", type=int, default=300, help="rendered frames (a multiple of 3)")
    p.add_argument("--rounds", type=int, default=5, help="alternating rounds per pipeline")
    args = p.parse_args(argv)
    frames = list(arena_frames(1, True, args.frames - args.frames % 3))
    versions = f"python {platform.python_version()}, numpy {np.__version__}"
    print(f"{len(frames)} frames, {args.rounds} rounds; {versions}")
    print("load average " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{'pipeline':10s}{'reference ms':>14s}{'package ms':>12s}{'ratio':>8s}")
    for name, (reference, package) in PIPELINES.items():
        package(frames[:3])  # the hue tables are built on first use
        reference_ms, package_ms = [], []
        for _ in range(args.rounds):
            reference_ms.append(ms_per_frame(reference, frames))
            package_ms.append(ms_per_frame(package, frames))
        old, new = min(reference_ms), min(package_ms)
        print(f"{name:10s}{old:14.3f}{new:12.3f}{old / new:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
