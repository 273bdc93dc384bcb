"""Fault schedules: a fixed list from a JSON file, or drawn from a seeded numpy Generator.

A fault fires once, when the world's simulated time (as the harness observes it) reaches
`at`: in lockstep that ties faults to the run's progress, not to how loaded the machine
is.  Durations (a hang, the world's downtime, a radio burst, a partition) are wall
seconds, because that is what a stopped process or a cut link costs.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chaos.errors import ScheduleError

KILL_ROBOT, ADD_ROBOT, HANG_ROBOT = "kill_robot", "add_robot", "hang_robot"
KILL_WORLD, RADIO_LOSS, PARTITION = "kill_world", "radio_loss", "partition"
KINDS = (KILL_ROBOT, ADD_ROBOT, HANG_ROBOT, KILL_WORLD, RADIO_LOSS, PARTITION)
DEFAULT_DURATION_S = {HANG_ROBOT: 2.5, KILL_WORLD: 1.0, RADIO_LOSS: 5.0, PARTITION: 6.0}
"""A hang of 2.5 s outlasts the harness' 1 s straggler timeout but not the 3 s Zenoh lease;
a 6 s partition outlasts the lease, so the world marks the body inert."""
MAX_DURATION_S = 3600.0
FIELDS = {"kind", "at", "robot", "duration", "loss"}


@dataclass(frozen=True)
class FaultSpec:
    """One scheduled fault. `robot` None: a robot picked at random when it fires."""

    kind: str
    at: float
    robot: int | None = None
    duration: float = 0.0
    loss: float = 1.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _number(item: dict[str, Any], key: str, default: float, lo: float, hi: float) -> float:
    value = item.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScheduleError(f"fault field {key!r} must be a number, not {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ScheduleError(f"fault field {key!r}={value!r} is outside [{lo}, {hi}]")
    return float(value)


def parse_fault(item: Any) -> FaultSpec:
    """One fault from its JSON object; every field is checked, unknown fields are refused."""
    if not isinstance(item, dict):
        raise ScheduleError(f"a fault must be a JSON object, not {item!r}")
    unknown = set(item) - FIELDS
    if unknown:
        raise ScheduleError(
            f"unknown fault field(s) {sorted(unknown)}; fields are {sorted(FIELDS)}"
        )
    kind = item.get("kind")
    if kind not in KINDS:
        raise ScheduleError(f"fault kind {kind!r} is not one of {list(KINDS)}")
    robot = item.get("robot")
    if robot is not None and (
        isinstance(robot, bool) or not isinstance(robot, int) or not 0 <= robot <= 9999
    ):
        raise ScheduleError(f"fault robot must be an id in 0..9999 or null, not {robot!r}")
    return FaultSpec(
        kind=kind,
        at=_number(item, "at", math.nan, 0.0, 1e9),
        robot=robot,
        duration=_number(item, "duration", DEFAULT_DURATION_S.get(kind, 0.0), 0.0, MAX_DURATION_S),
        loss=_number(item, "loss", 1.0, 0.0, 1.0),
    )


def load(path: str | Path) -> list[FaultSpec]:
    """A schedule file: {"faults": [{"kind", "at", "robot"?, "duration"?, "loss"?}, ...]}."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ScheduleError(f"cannot read schedule {path}: {exc}") from exc
    faults = data.get("faults") if isinstance(data, dict) else data
    if not isinstance(faults, list):
        raise ScheduleError(f"schedule {path} must hold a list of faults under 'faults'")
    return sorted((parse_fault(f) for f in faults), key=lambda f: f.at)


def random_schedule(
    rng: np.random.Generator, counts: dict[str, int], window: tuple[float, float]
) -> list[FaultSpec]:
    """`counts[kind]` faults of each kind at uniform times in `window` (simulated seconds);
    the targets are drawn when the faults fire, from the same generator."""
    start, end = window
    if not (0 <= start <= end and math.isfinite(end)):
        raise ScheduleError(f"fault window {start}:{end} must satisfy 0 <= start <= end")
    faults = []
    for kind in KINDS:  # a fixed order, so one seed gives one schedule
        n = counts.get(kind, 0)
        if n < 0:
            raise ScheduleError(f"cannot schedule {n} faults of kind {kind}")
        for at in rng.uniform(start, end, size=n):
            faults.append(
                FaultSpec(kind, round(float(at), 2), duration=DEFAULT_DURATION_S.get(kind, 0.0))
            )
    return sorted(faults, key=lambda f: f.at)
