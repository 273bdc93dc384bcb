"""Invariants checked on every ground-truth message of a chaos run.

- cubes unchanged: every truth message holds the number of cubes of the first one;
- cubes inside: every cube centre is strictly inside the arena;
- dead bodies inert: a robot whose process the harness killed is `inert` in every truth
  message that arrives more than DEAD_GRACE_S after the kill;
- inert bodies are not self-propelled.  An inert body has zero commanded velocity (the
  world zeroes it when the token goes), so it may only move when something pushes it:
  between two consecutive truth messages in which it is inert, it may move more than
  DRIFT_TOLERANCE_M only if a live robot, or a cube that moved, is within contact
  distance of it.  A hung (SIGSTOPped) robot's process is alive, so its body keeps its
  last command; that is not a violation.

A world resumed from a checkpoint puts bodies back where the checkpoint had them: the
pair of messages across a restart is not compared.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

DEAD_GRACE_S = 1.0
"""Wall seconds from a kill -9 to the body being inert (measured: a few ms)."""
DRIFT_TOLERANCE_M = 0.005
"""An inert body coasts to rest on floor friction: 2.5 mm from 0.2 m/s."""
CONTACT_MARGIN_M = 0.02
MAX_EXAMPLES = 5


@dataclass
class Check:
    name: str
    ok: bool = True
    checked: int = 0
    violations: int = 0
    examples: list[str] = field(default_factory=list)

    def fail(self, text: str) -> None:
        self.ok = False
        self.violations += 1
        if len(self.examples) < MAX_EXAMPLES:
            self.examples.append(text)

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "checked": self.checked,
            "violations": self.violations,
            "examples": self.examples,
        }


def _dist(a: list[float], b: list[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


@dataclass
class Invariants:
    """Fed each truth message as it arrives; `dead_since` says which processes are dead."""

    dead_since: Callable[[], dict[int, float]]
    cubes: Check = field(default_factory=lambda: Check("cubes_unchanged"))
    inside: Check = field(default_factory=lambda: Check("cubes_inside_arena"))
    dead_inert: Check = field(default_factory=lambda: Check("dead_bodies_inert"))
    not_propelled: Check = field(default_factory=lambda: Check("inert_not_self_propelled"))
    cube_count: int | None = None
    travel_m: dict[int, float] = field(default_factory=dict)
    """Distance each robot's body covered while alive: live robots keep working."""
    _prev: dict[str, Any] | None = None

    def world_restarted(self) -> None:
        self._prev = None

    def feed(self, truth: dict[str, Any], wall: float) -> None:
        try:
            self._feed(truth, wall)
        except (KeyError, TypeError, IndexError, ValueError) as exc:
            self.cubes.fail(f"malformed truth message at t={truth.get('t')}: {exc}")

    def _feed(self, truth: dict[str, Any], wall: float) -> None:
        t = truth["t"]
        cubes = truth["cubes"]
        self.cubes.checked += 1
        if self.cube_count is None:
            self.cube_count = len(cubes)
        elif len(cubes) != self.cube_count:
            self.cubes.fail(f"t={t}: {len(cubes)} cubes, {self.cube_count} at the start")
        w, h = truth["arena"]["width"], truth["arena"]["height"]
        self.inside.checked += 1
        for i, (x, y, _) in enumerate(cubes):
            if not (0 < x < w and 0 < y < h):
                self.inside.fail(f"t={t}: cube {i} at ({x:.3f}, {y:.3f}) is outside {w}x{h} m")
        dead = self.dead_since()
        robots = {r["id"]: r for r in truth["robots"]}
        for rid, since in dead.items():
            body = robots.get(rid)
            if body is None or wall - since < DEAD_GRACE_S:
                continue
            self.dead_inert.checked += 1
            if body["status"] != "inert":
                self.dead_inert.fail(
                    f"t={t}: robot {rid} is {body['status']} {wall - since:.1f} s after its kill"
                )
        prev, self._prev = self._prev, truth
        if prev is None or t <= prev["t"]:
            return
        self._check_propulsion(prev, truth)

    def _check_propulsion(self, prev: dict[str, Any], truth: dict[str, Any]) -> None:
        before = {r["id"]: r for r in prev["robots"]}
        pushers = [
            (r["pose"], r["radius"], _dist(r["pose"], before[r["id"]]["pose"]))
            for r in truth["robots"]
            if r["status"] == "alive" and r["id"] in before
        ]
        for r in truth["robots"]:
            if r["status"] == "alive" and r["id"] in before:
                step = _dist(r["pose"], before[r["id"]]["pose"])
                self.travel_m[r["id"]] = self.travel_m.get(r["id"], 0.0) + step
        cube_reach = truth["cube_size"] * math.sqrt(2) / 2
        moved_cubes = [
            (c, _dist(c, p))
            for c, p in zip(truth["cubes"], prev["cubes"], strict=False)
            if _dist(c, p) > 1e-4
        ]
        for body in truth["robots"]:
            old = before.get(body["id"])
            if old is None or body["status"] != "inert" or old["status"] != "inert":
                continue
            self.not_propelled.checked += 1
            moved = _dist(body["pose"], old["pose"])
            if moved <= DRIFT_TOLERANCE_M:
                continue
            r = body["radius"]
            pushed = any(
                _dist(body["pose"], pose) <= r + pr + CONTACT_MARGIN_M + step
                for pose, pr, step in pushers
            ) or any(
                _dist(body["pose"], c) <= r + cube_reach + CONTACT_MARGIN_M + step
                for c, step in moved_cubes
            )
            if not pushed:
                self.not_propelled.fail(
                    f"t={prev['t']}..{truth['t']}: inert robot {body['id']} moved "
                    f"{moved * 1000:.1f} mm with nothing in contact"
                )

    def checks(self) -> list[Check]:
        return [self.cubes, self.inside, self.dead_inert, self.not_propelled]
