"""The strategies a robot can run: each builds the clustering tasks the Starter owns."""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

from clustering.behavior import Status
from clustering.broadcaster import broadcast_tasks
from clustering.implicit import implicit_tasks
from clustering.local import age_tasks, local_tasks
from clustering.wander import wander_tasks
from robotics.runtime import Devices

StrategyFactory = Callable[[Devices, Status, int], list[Coroutine[Any, Any, None]]]
"""(devices, status, seed): the seed of the robot's random choices (`swarm-robot --seed`)."""

STRATEGIES: dict[str, StrategyFactory] = {
    "implicit": implicit_tasks,
    "broadcast": broadcast_tasks,
    "local": local_tasks,
    "age": age_tasks,
    "wander": wander_tasks,
}
