"""Strategy `implicit` (thesis case 0): push to the largest known cluster, no radio.

A common cluster point emerges from the density estimates alone (thesis 2.5, 6.2.2).
Behaviour priority avoidance > pushing > exploration (6.1) is the transition table.
The explicit strategies (clustering.local, clustering.broadcaster) build on the same
parts and add communication.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass
from typing import Any

import numpy as np

from clustering.behavior import Behavior, Result, Status
from clustering.closing import ClosingWatch
from clustering.cluster import ClusterPoint
from clustering.commander import Commander
from clustering.explorer import Avoider, Explorer
from clustering.pusher import Pusher
from clustering.sir import SIR
from clustering.vision import default_tables
from robotics.runtime import Devices

AVOID_ON = {Result.STALLED, Result.OBSTACLE, Result.ROBOT_FOUND}


def transition(current: str, result: Result) -> str:
    if result in AVOID_ON:
        return "avoid"
    if current == "explore" and result is Result.CUBE_FOUND:
        return "push"
    return "explore"


@dataclass
class Parts:
    """What every clustering strategy runs: SIR, the cluster point and the behaviours."""

    sir: SIR
    cluster: ClusterPoint
    behaviors: dict[str, Behavior]


def build_parts(
    devices: Devices,
    status: Status,
    seed: int,
    cluster: ClusterPoint | None = None,
    watch: ClosingWatch | None = None,
    called: Callable[[Devices, SIR], Awaitable[bool]] | None = None,
) -> Parts:
    """`cluster`: a ClusterPoint subclass; `watch` and `called`: let the Explorer report
    moving obstacles, and robots calling it (clustering.explorer)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, devices.robot_id, 0xC1]))
    sir = SIR(devices, default_tables())
    point = ClusterPoint() if cluster is None else cluster
    behaviors: dict[str, Behavior] = {
        "explore": Explorer(devices, sir, point, status, rng, watch, called),
        "push": Pusher(devices, sir, point, status, rng),
        "avoid": Avoider(devices, sir, rng),
    }
    return Parts(sir, point, behaviors)


def implicit_tasks(devices: Devices, status: Status, seed: int) -> list[Coroutine[Any, Any, None]]:
    parts = build_parts(devices, status, seed)
    commander = Commander(devices, status, parts.behaviors, "explore", transition)
    return [parts.sir.run(), commander.run()]
