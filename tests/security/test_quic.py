"""The other secure link: QUIC (TLS 1.3 over UDP), for networks where a TLS-over-TCP
link could be held open by a blocked write (docs/decisions.md, "Secure links: TLS over
TCP, or QUIC").  A swarm runs on it as on TLS, and a killed robot's body goes inert
after the lease, since UDP has no connection for the kernel to reset."""

from __future__ import annotations

import asyncio
import json
import signal
import time
import uuid

import pytest

from robotics.launcher import Launcher
from tests.helpers import WAIT_S
from world import net
from world.net import LEASE_MS
from world.protocol import Keys

pytestmark = pytest.mark.slow


async def _robot(launcher: Launcher, keys: Keys, rid: int) -> dict[str, object]:
    session = launcher.open_session("operator")
    try:
        replies = await net.query(session, keys.admin("status"), b"{}", 5.0)
    finally:
        session.close()
    if not replies or replies[0].ok is None:
        return {}
    robots = json.loads(replies[0].ok.payload.to_bytes())["robots"]
    return next((r for r in robots if r["id"] == rid), {})


async def test_a_swarm_runs_over_quic_and_a_killed_robot_goes_inert_after_the_lease() -> None:
    launcher = Launcher(
        world_name=f"quic-{uuid.uuid4().hex[:6]}", echo=False, transport="quic", robot_ids=[1]
    )
    keys = Keys(launcher.world_name)
    try:
        assert launcher.endpoint.startswith("quic/")
        await launcher.start_world(["--cubes", "3", "--no-noise", "--log-level", "WARNING"])
        await launcher.start_robot(1, ["--strategy", "wander", "--autostart"])
        async with asyncio.timeout(WAIT_S):
            while (await _robot(launcher, keys, 1)).get("status") != "alive":
                await asyncio.sleep(0.2)
        killed = time.monotonic()
        launcher.signal("robot 1", signal.SIGKILL)
        async with asyncio.timeout(WAIT_S):
            while (await _robot(launcher, keys, 1)).get("status") != "inert":
                await asyncio.sleep(0.1)
        assert time.monotonic() - killed < LEASE_MS / 1000 + 5.0
    finally:
        await launcher.shutdown()
