"""Commander (thesis 5.2, 5.3): runs one behaviour at a time, chosen by the last result code.

The Commander never interrupts a behaviour.  If the world goes away (or refuses a
request), the running behaviour fails with a RoboticsError; the Commander then waits
until the robot has a body again and starts over from its first behaviour.  Cancelling the Commander (the
Starter stopping the clustering) stops the motors on the way out.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable, Mapping

from clustering.behavior import Behavior, Result, Status
from robotics.errors import RoboticsError
from robotics.runtime import Devices, until_world

log = logging.getLogger("swarm.robot")
Transition = Callable[[str, Result], str]
RETRY_S = 1.0


class Commander:
    def __init__(
        self,
        devices: Devices,
        status: Status,
        behaviors: Mapping[str, Behavior],
        first: str,
        transition: Transition,
    ) -> None:
        if first not in behaviors:
            raise ValueError(f"first behaviour {first!r} is not one of {list(behaviors)}")
        self.devices, self.status, self.behaviors = devices, status, behaviors
        self.first, self.transition = first, transition
        self.history: list[tuple[str, Result]] = []

    async def run(self) -> None:
        current = self.first
        telemetry = getattr(self.devices, "telemetry", None)  # test doubles may have none
        try:
            while True:
                self.status.behavior = self.behaviors[current].name
                if telemetry is not None:
                    telemetry.set_behavior(self.status.behavior)
                # A behaviour's device calls fail once the world has gone away during it
                # (WorldLink.behaviour_scope); test doubles without a link run unscoped.
                link = getattr(self.devices, "link", None)
                scope = link.behaviour_scope() if link is not None else contextlib.nullcontext()
                try:
                    with scope:
                        result = await self.behaviors[current].run()
                except RoboticsError as exc:
                    # The world is gone, or refused a request: pause, then start over once the
                    # robot has a body again.  A swarm robot never gives up for good.
                    log.info("robot %d: %s; behaviours paused", self.devices.robot_id, exc)
                    self.status.note = "world unavailable"
                    await until_world(self.devices)
                    await self.devices.timer.sleep(RETRY_S)
                    self.status.note = ""
                    current = self.first
                    continue
                self.history = [*self.history[-49:], (current, result)]
                nxt = self.transition(current, result)
                log.debug(
                    "robot %d: %s -> %s (%s) at t=%.1f",
                    self.devices.robot_id,
                    current,
                    nxt,
                    result.value,
                    self.devices.timer.now(),
                )
                if nxt not in self.behaviors:
                    raise ValueError(
                        f"transition from {current!r} on {result} names unknown {nxt!r}"
                    )
                current = nxt
        finally:
            if telemetry is not None:
                telemetry.clear()
            with contextlib.suppress(RoboticsError, TimeoutError):
                async with asyncio.timeout(2.0):
                    await self.devices.drive.stop()
