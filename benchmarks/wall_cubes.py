"""Which behaviour put each cube against a wall: an analysis of a recorded run.

A cube against a wall can never be pushed away from it again (a robot cannot get behind
it), so every such event costs a run its single cluster.  This reads a recording
(`swarm-demo --record FILE.mcap`), finds each time a cube enters the wall band of
`clustering.demo.against_walls`, and names the nearest robot and the behaviour it was
running then (from its telemetry).  It then adds up every move of a cube towards the
wall nearest it while within NEAR_WALL_M of one, by the nearest robot's behaviour, how
that robot moved (forward, backing up, turning) and where the cube was (in front,
behind, beside): a robot backing up is blind, as the thesis robots were, since no PSD
looks back (thesis 2.1).  It also lists each spell in which a robot's cluster
point lay behind a wall (dead reckoning drift: a robot pushing to such a point pushes its
cubes into that wall).  The robots never see any of this: it is an observer's analysis of
ground truth.

    python benchmarks/wall_cubes.py run.mcap
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections import Counter
from typing import Any

from clustering.demo import WALL_BAND_CUBES
from clustering.sir import Pose2
from viewer.errors import RecordingError
from viewer.recording import Recording, latest


def wall_gap(truth: dict[str, Any], x: float, y: float) -> float:
    w, h = truth["arena"]["width"], truth["arena"]["height"]
    return min(x, y, w - x, h - y)


def entries(rec: Recording) -> list[dict[str, Any]]:
    """Every entry of a cube into the wall band, with the nearest robot and its behaviour."""
    band = WALL_BAND_CUBES * rec.truths[0][1]["cube_size"]
    inside: dict[int, bool] = {}
    found = []
    for t, truth in rec.truths:
        for i, (x, y, _) in enumerate(truth["cubes"]):
            now = wall_gap(truth, x, y) < band
            if now and not inside.get(i, True):
                found.append(_blame(rec, t, truth, i, x, y))
            inside[i] = now
    last = {entry["cube"]: entry for entry in found}
    for entry in found:
        entry["stays"] = last[entry["cube"]] is entry and inside[entry["cube"]]
    return found


def _blame(
    rec: Recording, t: float, truth: dict[str, Any], cube: int, x: float, y: float
) -> dict[str, Any]:
    robots = [r for r in truth["robots"] if r["status"] == "alive"]
    near = min(robots, key=lambda r: math.hypot(r["pose"][0] - x, r["pose"][1] - y))
    status = latest(rec.statuses.get(near["id"], []), t) or {}
    return {
        "t": t,
        "cube": cube,
        "robot": near["id"],
        "robot_m": math.hypot(near["pose"][0] - x, near["pose"][1] - y),
        "behavior": status.get("behavior") or "?",
        "cluster_point": rec.cluster_point(near, t),
    }


NEAR_WALL_M = 0.25
"""Moves of cubes nearer a wall than this are counted: farther out, a robot can still get
between the cube and the wall (`clustering.walls.ROOM_M`)."""
STILL_M = 0.002
"""A robot that moved less than this along its heading between two truths only turned."""
CUBE_SIDE_M = 0.03
"""A cube less than this ahead of or behind the robot's centre is beside it."""


def _motion(step: float) -> str:
    return "forward" if step > STILL_M else "backing" if step < -STILL_M else "turning"


def _side(ahead: float) -> str:
    return "in front" if ahead > CUBE_SIDE_M else "behind" if ahead < -CUBE_SIDE_M else "beside"


def moves_to_walls(rec: Recording) -> dict[tuple[str, str, str], float]:
    """Metres that cubes near a wall moved towards it, by (behaviour, motion, cube's side)
    of the robot nearest the cube before the move."""
    moved: dict[tuple[str, str, str], float] = {}
    for (_, before), (t, after) in itertools.pairwise(rec.truths):
        now = {r["id"]: r for r in after["robots"]}
        robots = [(r, now[r["id"]]) for r in before["robots"] if r["id"] in now]
        for c0, c1 in zip(before["cubes"], after["cubes"], strict=False):
            g0, g1 = wall_gap(before, c0[0], c0[1]), wall_gap(after, c1[0], c1[1])
            if g1 >= NEAR_WALL_M or g0 - g1 <= 1e-4 or not robots:
                continue
            r0, r1 = min(robots, key=lambda rr: math.dist(rr[0]["pose"][:2], c0[:2]))
            x, y, theta = r0["pose"]
            seen_from = Pose2(x, y, math.degrees(theta))
            step, _ = seen_from.to_local(*r1["pose"][:2])
            ahead, _ = seen_from.to_local(c0[0], c0[1])
            motion, side = _motion(step), _side(ahead)
            status = latest(rec.statuses.get(r1["id"], []), t) or {}
            key = (status.get("behavior") or "?", motion, side)
            moved[key] = moved.get(key, 0.0) + g0 - g1
    return moved


MERGE_S = 10.0
"""Spells this close together are one: a point on the wall line flickers across it."""


def behind_walls(rec: Recording) -> list[tuple[int, float, float, float]]:
    """(robot, from, to, deepest metres) of each spell with its cluster point behind a wall."""
    spells: list[tuple[int, float, float, float]] = []
    open_: dict[int, tuple[float, float, float]] = {}
    for t, truth in rec.truths:
        seen = set()
        for robot in truth["robots"]:
            point = rec.cluster_point(robot, t)
            if robot["status"] != "alive" or not point:
                continue
            x, y = point
            depth = -wall_gap(truth, x, y)
            if depth > 0:
                seen.add(robot["id"])
                start, _, deepest = open_.get(robot["id"], (t, t, 0.0))
                open_[robot["id"]] = (start, t, max(deepest, depth))
        for rid in [r for r in open_ if r not in seen]:
            spells.append((rid, *open_.pop(rid)))
    spells += [(rid, *spell) for rid, spell in open_.items()]
    merged: list[tuple[int, float, float, float]] = []
    for spell in sorted(spells):
        last = merged[-1] if merged else None
        if last and last[0] == spell[0] and spell[1] - last[2] < MERGE_S:
            merged[-1] = (last[0], last[1], spell[2], max(last[3], spell[3]))
        else:
            merged.append(spell)
    return sorted(merged, key=lambda s: s[1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", help="an MCAP file written by swarm-demo --record")
    args = p.parse_args()
    try:
        rec = Recording.load(args.recording)
    except RecordingError as exc:
        p.exit(1, f"{p.prog}: {exc}\n")
    found = entries(rec)
    print(f"{'t':>8} {'cube':>4} {'robot':>5} {'at m':>5}  behaviour      stays  its cluster point")
    for e in found:
        point = e["cluster_point"]
        where = f"({point[0]:.2f}, {point[1]:.2f})" if point else "none"
        print(
            f"{e['t']:8.1f} {e['cube']:4d} {e['robot']:5d} {e['robot_m']:5.2f}  "
            f"{e['behavior']:<14} {'yes' if e['stays'] else 'no ':<5}  {where}"
        )
    stays = Counter(e["behavior"] for e in found if e["stays"])
    print(
        f"\n{len(found)} entries into the wall band; of the cubes still there at the end, by behaviour:"
    )
    for behavior, n in stays.most_common():
        print(f"  {behavior:<14} {n}")
    moved = moves_to_walls(rec)
    print(
        f"\nmetres that cubes within {NEAR_WALL_M} m of a wall moved towards it, "
        "by the nearest robot's behaviour, motion and side of the cube:"
    )
    for (behavior, motion, side), metres in sorted(moved.items(), key=lambda kv: -kv[1]):
        print(f"  {metres:6.3f}  {behavior:<14} {motion:<8} cube {side}")
    spells = behind_walls(rec)
    print(f"\n{len(spells)} spells of a cluster point behind a wall:")
    for rid, start, end, deepest in spells:
        print(f"  robot {rid}: {start:.0f} to {end:.0f} s, up to {deepest:.2f} m behind")


if __name__ == "__main__":
    main()
