"""Where each robot's cluster point lies in the arena, through a recorded run.

Does a common cluster point emerge, and does it stay common?  A robot knows its cluster
point only in its own frame (thesis 6.1.1); its telemetry and the truth place it in the
arena (`viewer.frames.own_to_arena`).  Every `--every` simulated seconds this prints how
many robots' points agree (the largest group within `--agree` m of one of them), the
clusters of cubes, and which cluster each robot's point lies at.  At the end it counts,
per robot, the jumps of its point by more than `--agree` m between two truths: an
adoption (6.2.3 step 3, or a meeting), not drift, which moves a point centimetres.  It is
an observer's analysis of ground truth; no robot sees any of it.

    python benchmarks/cluster_points.py run.mcap [--every 300] [--agree 0.3]
"""

from __future__ import annotations

import argparse
import itertools
import math
from typing import Any

import numpy as np

from viewer.errors import RecordingError
from viewer.recording import Recording
from world.metrics import clusters, link_distance_for

Point = tuple[float, float]
MIN_CLUSTER = 3
"""Smaller groups of cubes are not listed as clusters."""


def points(rec: Recording, t: float, truth: dict[str, Any]) -> dict[int, Point]:
    """Each live robot's cluster point in the arena, from its latest telemetry at `t`."""
    found = {}
    for robot in truth["robots"]:
        point = rec.cluster_point(robot, t)
        if robot["status"] == "alive" and point:
            found[robot["id"]] = point
    return found


def agreeing(places: list[Point], radius: float) -> int:
    """The most points within `radius` of one of them (itself included)."""
    return max((sum(math.dist(p, q) <= radius for q in places) for p in places), default=0)


def cube_clusters(truth: dict[str, Any]) -> list[tuple[int, Point]]:
    """(size, centre) of each cluster of at least MIN_CLUSTER cubes, largest first."""
    xy = np.array([(x, y) for x, y, _ in truth["cubes"]], dtype=float).reshape(-1, 2)
    labels = np.array(clusters(xy, link_distance_for(truth["cube_size"])).labels, dtype=int)
    found = []
    for label in set(labels.tolist()):
        members = xy[labels == label]
        if len(members) >= MIN_CLUSTER:
            found.append((len(members), (float(members[:, 0].mean()), float(members[:, 1].mean()))))
    return sorted(found, reverse=True)


def jumps(tracks: dict[int, list[Point]], radius: float) -> dict[int, int]:
    """Per robot, how often its point moved more than `radius` from one sample to the next."""
    return {
        rid: sum(math.dist(a, b) > radius for a, b in itertools.pairwise(track))
        for rid, track in tracks.items()
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", help="an MCAP file written by swarm-demo --record")
    p.add_argument("--every", type=float, default=300.0, help="simulated seconds per line")
    p.add_argument("--agree", type=float, default=0.3, help="metres within which points agree")
    args = p.parse_args()
    if args.every <= 0 or args.agree <= 0:
        p.error("--every and --agree must be positive")
    try:
        rec = Recording.load(args.recording)
    except RecordingError as exc:
        p.exit(1, f"{p.prog}: {exc}\n")
    tracks: dict[int, list[Point]] = {}
    next_line = rec.t0
    for t, truth in rec.truths:
        here = points(rec, t, truth)
        for rid, place in here.items():
            tracks.setdefault(rid, []).append(place)
        if t >= next_line and here:
            next_line += args.every
            print(line(t, here, cube_clusters(truth), args.agree))
    sizes = "+".join(str(size) for size, _ in cube_clusters(rec.final_truth))
    print(f"{rec.t1:7.0f} s  clusters {sizes or '-'} at the end")
    print(f"\njumps of more than {args.agree} m, per robot:")
    for rid, n in sorted(jumps(tracks, args.agree).items()):
        print(f"  robot {rid}: {n}")


def line(t: float, here: dict[int, Point], found: list[tuple[int, Point]], agree: float) -> str:
    """One sample: agreement, clusters, and the cluster (by size) each point lies at."""
    at = []
    for rid, place in sorted(here.items()):
        near = [size for size, centre in found if math.dist(place, centre) <= agree]
        at.append(f"r{rid}:{near[0] if near else '-'}")
    sizes = "+".join(str(size) for size, _ in found) or "-"
    agreed = agreeing(list(here.values()), agree)
    return f"{t:7.0f} s  agree {agreed}/{len(here)}  clusters {sizes:<14} points at {' '.join(at)}"


if __name__ == "__main__":
    main()
