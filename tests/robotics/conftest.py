"""Fixtures of the robot runtime tests, on top of the world fixtures of tests/conftest.py."""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import AsyncExitStack
from typing import Any

import pytest

from robotics.runtime import Devices
from tests.helpers import RunningWorld
from tests.robotics.support import RecordingLauncher, process_gone, running_robot, unique_world

RobotFactory = Callable[..., Awaitable[Devices]]


@pytest.fixture
async def robot_factory(world_factory: Any) -> AsyncIterator[RobotFactory]:
    """`await robot_factory(world, id, pose=None, radio=None, register=True)`: in-process
    robot devices on their own Zenoh session; closed (motors stopped) before the world."""
    async with AsyncExitStack() as stack:

        async def make(world: RunningWorld, robot_id: int, *args: Any, **kwargs: Any) -> Devices:
            return await stack.enter_async_context(running_robot(world, robot_id, *args, **kwargs))

        yield make


@pytest.fixture
async def launcher() -> AsyncIterator[RecordingLauncher]:
    """A Launcher on a free port with a unique world name, secure (the default: its own
    deployment of credentials; join it with `launcher.open_session("operator")`); every
    child is gone afterwards."""
    launch = RecordingLauncher(world_name=unique_world("proc"))
    try:
        yield launch
    finally:
        await launch.shutdown()
        leftovers = [n for n, c in launch.children.items() if not process_gone(c.process.pid)]
        assert not leftovers, f"children still running after shutdown: {leftovers}"
