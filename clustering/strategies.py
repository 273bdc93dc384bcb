"""The strategies a robot can run: each builds the clustering tasks the Starter owns."""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

from clustering.behavior import Status
from clustering.wander import wander_tasks
from robotics.runtime import Devices

StrategyFactory = Callable[[Devices, Status], list[Coroutine[Any, Any, None]]]

STRATEGIES: dict[str, StrategyFactory] = {
    "wander": wander_tasks,
}
