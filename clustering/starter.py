"""Starter (thesis 5.2, 5.3): the UI's single entry point to start and stop the clustering.

It owns the clustering tasks (SIR, Commander and, with broadcasting, Broadcaster) as one
child task group, so that stopping cancels them all together and leaves the motors
stopped, and starting again builds them afresh.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable, Coroutine
from typing import Any

from clustering.behavior import Status
from robotics.errors import RoboticsError
from robotics.runtime import Devices

log = logging.getLogger("swarm.robot")
TaskFactory = Callable[[], list[Coroutine[Any, Any, None]]]


class Starter:
    def __init__(self, devices: Devices, status: Status, make_tasks: TaskFactory) -> None:
        self.devices, self.status, self.make_tasks = devices, status, make_tasks
        self._want_run = asyncio.Event()
        self._want_stop = asyncio.Event()

    @property
    def running(self) -> bool:
        return self._want_run.is_set()

    def start(self) -> None:
        self._want_stop.clear()
        self._want_run.set()

    def stop(self) -> None:
        self._want_run.clear()
        self._want_stop.set()

    async def run(self) -> None:
        """Task: run the clustering tasks between start() and stop()."""
        while True:
            await self._want_run.wait()
            self.status.state = "running"
            log.info("robot %d: clustering started", self.devices.robot_id)
            clustering = asyncio.create_task(self._clustering(), name="clustering")
            stop = asyncio.create_task(self._want_stop.wait(), name="stop-request")
            try:
                await asyncio.wait({clustering, stop}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                for task in (clustering, stop):
                    task.cancel()
                # return_exceptions: a failed clustering is reported below, not re-raised
                # here, which would take the whole robot process down with it.
                await asyncio.gather(clustering, stop, return_exceptions=True)
            if clustering.done() and not clustering.cancelled() and clustering.exception():
                log.error(
                    "robot %d: clustering failed: %r", self.devices.robot_id, clustering.exception()
                )
                self._want_run.clear()
            with contextlib.suppress(RoboticsError, TimeoutError):
                async with asyncio.timeout(2.0):
                    await self.devices.drive.stop()
            self.status.state = "stopped"
            self.status.behavior = "-"
            log.info("robot %d: clustering stopped", self.devices.robot_id)

    async def _clustering(self) -> None:
        # Behaviours live in simulated time: before the world's first tick (a world started
        # paused) their sensor readings would depend on which other robots happened to have
        # registered yet, and a seeded lockstep run would not repeat itself.
        await self.devices.timer.started.wait()
        async with asyncio.TaskGroup() as tg:
            for coro in self.make_tasks():
                tg.create_task(coro)
