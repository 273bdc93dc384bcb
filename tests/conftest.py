"""Fixtures shared by every test package: a free port, in-process worlds, client sessions.

The plumbing lives in tests/helpers.py, so module-scoped fixtures and helper threads can
use it without going through these function-scoped fixtures.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from typing import Any

import pytest
import zenoh

from tests import helpers
from tests.helpers import RunningWorld


@pytest.fixture
def free_port() -> int:
    return helpers.free_port()


@pytest.fixture
async def world_factory() -> AsyncIterator[Callable[..., Awaitable[RunningWorld]]]:
    """`await world_factory(scenario=None, *, sim=None, **WorldConfig fields)`, each on a free
    port; every world started is stopped and closed after the test."""
    worlds: list[RunningWorld] = []

    async def start(*args: Any, port: int | None = None, **kwargs: Any) -> RunningWorld:
        w = await helpers.start_world(port or helpers.free_port(), *args, **kwargs)
        worlds.append(w)
        return w

    yield start
    for w in reversed(worlds):
        await w.stop()


@pytest.fixture
async def world(world_factory: Callable[..., Awaitable[RunningWorld]]) -> RunningWorld:
    """A lockstep world with defaults: 5 cubes, noise off."""
    return await world_factory()


@pytest.fixture
def client_factory() -> Iterator[Callable[[int | RunningWorld], zenoh.Session]]:
    """`client_factory(port_or_world)`: a Zenoh session connected to the world (the link is up
    when given the world itself), closed after the test."""
    sessions: list[zenoh.Session] = []

    def connect(target: int | RunningWorld) -> zenoh.Session:
        if isinstance(target, RunningWorld):
            session = helpers.client_session(target.port, target.session.zid())
        else:
            session = helpers.client_session(target)
        sessions.append(session)
        return session

    yield connect
    for s in sessions:
        s.close()
