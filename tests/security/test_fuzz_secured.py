"""The fuzz corpus of tests/world/test_fuzz.py against a secured deployment: real router,
world and robot processes with their swarm-keys logins, attacked with robot 2's
credentials and with the operator's.  What the access policy lets through must still
be refused or counted by the world; afterwards the swarm goes on, and no process logged
a traceback or an unexpected error."""

from __future__ import annotations

import asyncio
import json
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import pytest
import zenoh
from hypothesis import given, settings

from tests.robotics.support import RecordingLauncher
from tests.security.conftest import ROBOTS, WORLD_ARGS, Heard
from tests.world.test_fuzz import FUZZ, LoopThread, batches, send_batch
from world import net
from world.protocol import Keys

pytestmark = pytest.mark.slow
WAIT_S = 60.0


@dataclass
class Deployed:
    bg: LoopThread
    launcher: RecordingLauncher
    keys: Keys
    operator: zenoh.Session
    fuzzers: dict[str, zenoh.Session]
    heard: Heard

    def status(self) -> dict[str, Any]:
        async def ask() -> dict[str, Any]:
            replies = await net.query(self.operator, self.keys.admin("status"), b"{}", 10.0)
            assert replies and replies[0].ok is not None, "the world answers the operator"
            data: dict[str, Any] = json.loads(replies[0].ok.payload.to_bytes())
            return data

        return self.bg.run(ask(), WAIT_S)


@pytest.fixture(scope="module")
def deployed() -> Iterator[Deployed]:
    bg = LoopThread()
    launcher = RecordingLauncher(world_name=f"fz-{uuid.uuid4().hex[:6]}", robot_ids=range(4))

    async def start() -> Deployed:
        await launcher.start_world([*WORLD_ARGS, "--straggler-timeout", "0.5"])
        keys = Keys(launcher.world_name)
        operator = launcher.open_session("operator")
        heard = Heard()
        operator.declare_subscriber(keys.clock, lambda s: heard.on(s))
        for rid in ROBOTS:
            await launcher.start_robot(rid, ["--strategy", "wander", "--autostart"])
        fuzzers = {u: launcher.open_session(u) for u in ("robot-2", "operator")}
        return Deployed(bg, launcher, keys, operator, fuzzers, heard)

    d = bg.run(start(), WAIT_S)
    try:
        yield d
    finally:
        for s in [*d.fuzzers.values(), d.operator]:
            s.close()
        bg.run(launcher.shutdown(), WAIT_S)
        bg.close()


async def _throw(d: Deployed, env: Any, batch: list[Any]) -> None:
    """The batch from each fuzzer: the world answers what reaches it once; what the
    policy denies, nobody."""
    for session in d.fuzzers.values():
        await send_batch(session, env, batch, every_query_arrives=False)


def test_the_fuzz_corpus_against_a_secured_swarm(deployed: Deployed) -> None:
    env = SimpleNamespace(
        world=SimpleNamespace(keys=deployed.keys), victim=SimpleNamespace(claim="v" * 32)
    )

    @settings(FUZZ, max_examples=40)
    @given(batch=batches)
    def one_batch(batch: list[Any]) -> None:
        deployed.bg.run(_throw(deployed, env, batch), WAIT_S)

    one_batch()
    # Undo what the operator's garbage may have changed, then the swarm must go on.
    for op, fields in (("pause_at", {"t": 0.0}), ("resume", {}), ("speed", {"speed": 1.0})):
        deployed.bg.run(
            net.query(deployed.operator, deployed.keys.admin(op), json.dumps(fields).encode(), 10.0)
        )
    before = deployed.status()
    assert before["rejected_total"] > 0, "garbage that passed the router was refused and counted"

    async def clock_moves() -> None:
        start = len(deployed.heard.samples)
        async with asyncio.timeout(WAIT_S):
            while len(deployed.heard.samples) < start + 50:
                deployed.heard.new.clear()
                await deployed.heard.new.wait()

    deployed.bg.run(clock_moves(), WAIT_S + 5)
    after = deployed.status()
    assert after["t"] > before["t"], "the clock advances"
    alive = {r["id"] for r in after["robots"] if r["status"] == "alive" and r["token"]}
    assert set(ROBOTS) <= alive, after["robots"]
    for name in ("world", "router", *(f"robot {r}" for r in ROBOTS)):
        assert name in deployed.launcher.alive(), f"{name} is still running"
        bad = [
            line
            for line in deployed.launcher.lines.get(name, [])
            if "Traceback" in line or "unexpected error" in line
        ]
        assert not bad, f"{name} logged: {bad[:3]}"
