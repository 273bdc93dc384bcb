"""Starter (the UI's start/stop switch) with in-process devices: failures stay contained."""

from __future__ import annotations

import asyncio
import logging

import pytest

from clustering.behavior import Status
from clustering.starter import Starter
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import EMPTY, WAIT_S, poll


async def test_a_failing_clustering_is_reported_and_the_robot_lives_on(
    world_factory, robot_factory: RobotFactory, caplog: pytest.LogCaptureFixture
) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    status = Status(1, "broken")
    runs = 0

    async def drive_then_fail() -> None:
        nonlocal runs
        runs += 1
        await d.drive.set_speed(0.1, 0.0)
        await d.timer.sleep(0.3)
        raise ValueError("a behaviour bug")

    starter = Starter(d, status, lambda: [drive_then_fail()])
    task = asyncio.create_task(starter.run())
    try:
        with caplog.at_level(logging.ERROR, logger="swarm.robot"):
            starter.start()
            await poll(lambda: (runs == 1 and status.state == "stopped") or task.done())
            assert not task.done(), f"the Starter died: {task}"
            assert "clustering failed" in caplog.text and "a behaviour bug" in caplog.text
        assert not starter.running
        await poll(lambda: world.sim.record(1).controller.v_cmd == 0.0)
        # It can be started again, and stopped.
        starter.start()
        await poll(lambda: runs == 2)
        starter.stop()
        async with asyncio.timeout(WAIT_S):
            while status.state != "stopped":
                await asyncio.sleep(0.01)
        assert not task.done()
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
