"""Strategy `implicit` (thesis case 0): push to the largest known cluster, no radio.

A common cluster point emerges from the density estimates alone (thesis 2.5, 6.2.2).
Behaviour priority avoidance > pushing > exploration (6.1) is the transition table.
"""

from __future__ import annotations

from collections.abc import Coroutine
from typing import Any

import numpy as np

from clustering.behavior import Result, Status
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


def implicit_tasks(devices: Devices, status: Status, seed: int) -> list[Coroutine[Any, Any, None]]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, devices.robot_id, 0xC1]))
    sir = SIR(devices, default_tables())
    cluster = ClusterPoint()
    behaviors = {
        "explore": Explorer(devices, sir, cluster, status, rng),
        "push": Pusher(devices, sir, cluster, status, rng),
        "avoid": Avoider(devices, sir, rng),
    }
    commander = Commander(devices, status, behaviors, "explore", transition)
    return [sir.run(), commander.run()]
