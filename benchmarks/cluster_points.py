"""Where each robot's cluster point lies in the arena, through a recorded run.

Does a common cluster point emerge, and does it stay common?  A robot knows its cluster
point only in its own frame (thesis 6.1.1); its telemetry and the truth place it in the
arena (`viewer.frames.own_to_arena`).  Every `--every` simulated seconds this prints how
many robots' points agree (the largest group within `--agree` m of one of them), the
clusters of cubes, and which cluster each robot's point lies at.  At the end it counts,
per robot, the jumps of its point by more than `--agree` m between two truths: an
adoption (6.2.3 step 3, or a meeting), not drift, which moves a point centimetres.  It is
an observer's analysis of ground truth; no robot sees any of it.

`--summary` prints one line per recording instead: when all live robots' points (or at
least `--quorum` of them) first agreed, from when they agreed to the end, the share of
the run after the first agreement that they agreed, and when the largest cluster first
held half the cubes and all but one.  The first columns are the time to a common cluster
point that thesis 6.2.4 expects communication to shorten.

    python benchmarks/cluster_points.py run.mcap [--every 300] [--agree 0.3]
    python benchmarks/cluster_points.py --summary [--quorum 5] run1.mcap run2.mcap ...
"""

from __future__ import annotations

import argparse
import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from viewer.errors import RecordingError
from viewer.recording import Recording
from world.metrics import ClusterStats, clusters, link_distance_for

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


def cube_stats(truth: dict[str, Any]) -> tuple[np.ndarray, ClusterStats]:
    """The cubes' (x, y) in one truth, and their clusters as the world's metrics count them."""
    xy = np.array([(x, y) for x, y, _ in truth["cubes"]], dtype=float).reshape(-1, 2)
    return xy, clusters(xy, link_distance_for(truth["cube_size"]))


def cube_clusters(truth: dict[str, Any]) -> list[tuple[int, Point]]:
    """(size, centre) of each cluster of at least MIN_CLUSTER cubes, largest first."""
    xy, stats = cube_stats(truth)
    labels = np.array(stats.labels, dtype=int)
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


@dataclass(frozen=True)
class Common:
    """When a run's robots held one common cluster point (as `common` counts agreement)."""

    first: float | None
    """The first truth at which the live robots' points agreed."""
    settled: float | None
    """From this truth to the end they agreed; None if they did not agree at the end."""
    share: float
    """Of the truths from `first` on, the fraction at which they agreed."""


def common(samples: list[tuple[float, list[Point]]], radius: float, quorum: int = 0) -> Common:
    """Summarise (time, live robots' points) samples: first, lasting and share of agreement.

    They agree when at least `quorum` points (all of them if `quorum` is 0 or more than
    there are) lie within `radius` of one of them.  Samples with fewer than two points
    (before robots report, after they stop) say nothing and are left out.
    """
    flags = [
        (t, agreeing(p, radius) >= (min(quorum, len(p)) if quorum else len(p)))
        for t, p in samples
        if len(p) >= 2
    ]
    first = next((i for i, (_, ok) in enumerate(flags) if ok), None)
    if first is None:
        return Common(None, None, 0.0)
    settled = None
    for t, ok in reversed(flags):
        if not ok:
            break
        settled = t
    after = flags[first:]
    return Common(flags[first][0], settled, sum(ok for _, ok in after) / len(after))


def reached(rec: Recording, sizes: list[int]) -> list[float | None]:
    """For each size, the first truth at which the largest cluster of cubes had that many."""
    first: list[float | None] = [None] * len(sizes)
    for t, truth in rec.truths:
        largest = cube_stats(truth)[1].largest
        first = [t if f is None and largest >= n else f for f, n in zip(first, sizes, strict=True)]
    return first


def summary(name: str, rec: Recording, radius: float, quorum: int) -> str:
    """One recording's line for `--summary`, from the truths at which every live robot has
    reported its point (not while robots start, or stop at the end of the run).

    Beside the common point it gives when the largest cluster first held half the cubes
    and all but one: a common point can only speed the gathering, not the search for the
    last cube."""
    samples = []
    for t, truth in rec.truths:
        here = points(rec, t, truth)
        if len(here) == sum(robot["status"] == "alive" for robot in truth["robots"]):
            samples.append((t, list(here.values())))  # else a robot starts or stops
    found = common(samples, radius, quorum)
    cubes = len(rec.final_truth["cubes"])
    half, but_one = reached(rec, [cubes // 2, cubes - 1])
    return (
        f"{name:<14} {_s(found.first)} {_s(found.settled)} {found.share:6.0%}"
        f" {_s(half)} {_s(but_one)} {_s(rec.t1)}"
    )


def _s(t: float | None) -> str:
    return f"{'-' if t is None else round(t):>8}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", nargs="+", help="MCAP files written by swarm-demo --record")
    p.add_argument("--every", type=float, default=300.0, help="simulated seconds per line")
    p.add_argument("--agree", type=float, default=0.3, help="metres within which points agree")
    p.add_argument("--summary", action="store_true", help="one line per recording")
    p.add_argument(
        "--quorum", type=int, default=0, help="with --summary: points that must agree (0: all)"
    )
    args = p.parse_args()
    if args.every <= 0 or args.agree <= 0:
        p.error("--every and --agree must be positive")
    if args.quorum < 0:
        p.error("--quorum must be 0 (all) or more")
    if len(args.recording) > 1 and not args.summary:
        p.error("several recordings need --summary")
    if args.summary:
        who = f"at least {args.quorum}" if args.quorum else "all"
        print(f"common point: {who} live robots' points within {args.agree} m of one of them")
        print(
            f"{'run':<14} {'first':>8} {'lasting':>8} {'share':>6} {'half':>8} {'n-1':>8} {'end':>8}"
        )
    for path in args.recording:
        try:
            rec = Recording.load(path)
        except RecordingError as exc:
            p.exit(1, f"{p.prog}: {exc}\n")
        if args.summary:
            print(summary(Path(path).stem, rec, args.agree, args.quorum), flush=True)
        else:
            timeline(rec, args.every, args.agree)


def timeline(rec: Recording, every: float, agree: float) -> None:
    """Print agreement and clusters every `every` s, then each robot's jumps."""
    tracks: dict[int, list[Point]] = {}
    next_line = rec.t0
    for t, truth in rec.truths:
        here = points(rec, t, truth)
        for rid, place in here.items():
            tracks.setdefault(rid, []).append(place)
        if t >= next_line and here:
            next_line += every
            print(line(t, here, cube_clusters(truth), agree))
    sizes = "+".join(str(size) for size, _ in cube_clusters(rec.final_truth))
    print(f"{rec.t1:7.0f} s  clusters {sizes or '-'} at the end")
    print(f"\njumps of more than {agree} m, per robot:")
    for rid, n in sorted(jumps(tracks, agree).items()):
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
