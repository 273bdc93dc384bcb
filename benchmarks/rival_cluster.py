"""Can a Pusher take cubes off a rival cluster?  A lockstep probe on a recorded ending.

Runs that end with two clusters (`benchmarks/cluster_points.py` shows every robot's point
at the larger one, long before the end) leave the smaller one whole.  This probe takes
the final cubes of such a run (`swarm-demo --record`), puts the cluster point at the
largest cluster (dense enough that step 3 of 6.2.3 never replaces it), and runs one
Pusher in a noiseless lockstep world from each of `--directions` starts 0.6 m round every
other cluster of at least MIN_CUBES cubes, facing it.  Each line gives the Pusher's result
and how many of the rival's cubes it moved, and by how much nearer the cluster point.
The world and robot are the tests' in-process ones (`tests/clustering/lockstep.py`).

Without a recording, `--synthetic N` builds the case itself: a compact hexagonal rival of
N cubes at (0.7, 1.0) and a cluster of 19 at (1.45, 1.0).  `--cube-mass KG` sets the
cubes' mass (a recording does not hold it), to compare what a Pusher takes off a rival
against floor friction.

    python benchmarks/rival_cluster.py run.mcap [--directions 8]
    python benchmarks/rival_cluster.py --synthetic 7 [--cube-mass 0.15]
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clustering.sir import SIR  # noqa: E402
from clustering.vision import default_tables  # noqa: E402
from tests.clustering.lockstep import run_pusher  # noqa: E402
from tests.helpers import free_port, start_world  # noqa: E402
from tests.robotics.support import running_robot  # noqa: E402
from viewer.errors import RecordingError  # noqa: E402
from viewer.recording import Recording  # noqa: E402
from world.metrics import clusters, link_distance_for  # noqa: E402
from world.model import NoiseModel, Pose, Scenario  # noqa: E402

MIN_CUBES = 3
START_M = 0.6
"""Starts this far from the rival's centre: the Pusher approaches from the camera's range."""
MARGIN_M = 0.12
"""Starts nearer a wall than this are left out: no robot fits there."""
SYNTHETIC_RIVAL, SYNTHETIC_MAIN = (0.7, 1.0), (1.45, 1.0)
SYNTHETIC_PITCH_M = 0.051
"""Centre distance of neighbours in a synthetic cluster: 5 cm cubes 1 mm apart."""


async def probe(
    scenario: Scenario, rival: npt.NDArray[np.bool_], point: tuple[float, float], angle: float
) -> str:
    """One Pusher run from the start at `angle` round the rival; a line of results."""
    xy = np.array([(c.x, c.y) for c in scenario.cubes])
    centre = xy[rival].mean(0)
    x, y = centre + START_M * np.array([math.cos(angle), math.sin(angle)])
    if not (MARGIN_M < x < scenario.width - MARGIN_M and MARGIN_M < y < scenario.height - MARGIN_M):
        return f"  from ({x:.2f}, {y:.2f}): outside the arena"
    start = (float(x), float(y), math.degrees(angle) + 180.0)
    world = await start_world(free_port(), scenario)
    try:
        async with running_robot(world, 1, pose=(start[0], start[1], math.radians(start[2]))) as d:
            sir = SIR(d, default_tables())
            sir_task = asyncio.create_task(sir.run())
            await sir.poll()
            if await sir.look() is None:
                sir_task.cancel()
                return f"  from ({x:.2f}, {y:.2f}): no cube in view"
            result = await run_pusher(d, sir, sir_task, start, point)
        after = np.array([c[:2] for c in world.sim.truth()["cubes"]])
    finally:
        await world.stop()
    moved = np.linalg.norm(after - xy, axis=1) > 0.01
    nearer = np.linalg.norm(xy - point, axis=1) - np.linalg.norm(after - point, axis=1)
    gains = " ".join(f"{g:+.2f}" for g in nearer[rival & moved])
    return (
        f"  from ({x:.2f}, {y:.2f}): {result.value:<12} rival cubes moved {int((rival & moved).sum())}"
        f" (m nearer the point: {gains or '-'}), other cubes moved {int((~rival & moved).sum())}"
    )


def hexagonal(centre: tuple[float, float], n: int) -> list[tuple[float, float]]:
    """`n` (at most 19) touching cubes packed in rings round `centre`: a compact cluster."""
    d = SYNTHETIC_PITCH_M
    offsets = [(0.0, 0.0)]
    for ring in (1, 2):
        for k in range(6):
            a = k * math.pi / 3
            offsets.append((ring * d * math.cos(a), ring * d * math.sin(a)))
            if ring == 2:
                b = a + math.pi / 6
                offsets.append((math.sqrt(3) * d * math.cos(b), math.sqrt(3) * d * math.sin(b)))
    return [(centre[0] + x, centre[1] + y) for x, y in offsets[:n]]


def synthetic(n: int, cube_mass: float) -> Scenario:
    """A rival of `n` cubes beside a larger cluster, as `--synthetic` describes."""
    cubes = hexagonal(SYNTHETIC_RIVAL, n) + hexagonal(SYNTHETIC_MAIN, 19)
    return Scenario(
        noise=NoiseModel.off(),
        cubes=tuple(Pose(x, y, 0.0) for x, y in cubes),
        cube_mass=cube_mass,
    )


def recorded(path: str, cube_mass: float) -> Scenario:
    """The final cubes of a recorded run, in a noiseless world."""
    truth = Recording.load(path).final_truth
    return Scenario(
        width=truth["arena"]["width"],
        height=truth["arena"]["height"],
        noise=NoiseModel.off(),
        cubes=tuple(Pose(x, y, a) for x, y, a in truth["cubes"]),
        cube_mass=cube_mass,
    )


async def run(scenario: Scenario, directions: int) -> None:
    cubes = scenario.cubes
    print(f"cubes of {scenario.cube_mass * 1000:.0f} g")
    xy = np.array([(c.x, c.y) for c in cubes])
    labels = np.array(clusters(xy, link_distance_for(scenario.cube_size)).labels)
    sizes = np.bincount(labels)
    main = int(sizes.argmax())
    point = tuple(float(v) for v in xy[labels == main].mean(0))
    print(
        f"cluster point at the largest cluster ({sizes[main]} cubes), ({point[0]:.2f}, {point[1]:.2f})"
    )
    for label, size in enumerate(sizes):
        if label == main or size < MIN_CUBES:
            continue
        rival = labels == label
        cx, cy = xy[rival].mean(0)
        print(
            f"rival of {size} cubes at ({cx:.2f}, {cy:.2f}), {math.dist((cx, cy), point):.2f} m off:"
        )
        for k in range(directions):
            print(await probe(scenario, rival, (point[0], point[1]), 2 * math.pi * k / directions))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", nargs="?", help="an MCAP file written by swarm-demo --record")
    p.add_argument("--synthetic", type=int, metavar="N", help="a rival of N cubes, no recording")
    p.add_argument(
        "--cube-mass",
        type=float,
        default=Scenario().cube_mass,
        metavar="KG",
        help="the cubes' mass (default: today's default, whatever the recorded run had)",
    )
    p.add_argument("--directions", type=int, default=8, help="starts round each rival")
    p.add_argument("--debug", action="store_true", help="print the robot's debug log")
    args = p.parse_args()
    if args.directions < 1:
        p.error("--directions must be at least 1")
    if (args.recording is None) == (args.synthetic is None):
        p.error("give either a recording or --synthetic N")
    if args.synthetic is not None and not MIN_CUBES <= args.synthetic <= 19:
        p.error(f"--synthetic takes {MIN_CUBES} to 19 cubes")
    if not (math.isfinite(args.cube_mass) and args.cube_mass > 0):
        p.error("--cube-mass must be a positive number of kilograms")
    logging.getLogger("swarm.world").setLevel(logging.ERROR)  # each probe's robot leaves
    if args.debug:
        logging.basicConfig(format="    %(message)s")
        logging.getLogger("swarm.robot").setLevel(logging.DEBUG)
    try:
        scenario = (
            recorded(args.recording, args.cube_mass)
            if args.recording is not None
            else synthetic(args.synthetic, args.cube_mass)
        )
        asyncio.run(run(scenario, args.directions))
    except RecordingError as exc:
        p.exit(1, f"{p.prog}: {exc}\n")


if __name__ == "__main__":
    main()
