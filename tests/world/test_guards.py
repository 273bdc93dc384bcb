"""World-side guards against a peer that repeats itself: per-robot budgets checked before
any parsing (a camera budget of its own), rate-limited log lines per peer, and stragglers
that rejoin only by acking the current round.  The handlers are called directly on a
server that never declares anything: no network is needed to count what they do."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import pytest
import zenoh

from world import server as server_module
from world.guard import LogLimiter
from world.model import NoiseModel, Pose, Scenario
from world.protocol import Keys, dumps
from world.server import (
    ACK_RATE_PER_ROBOT,
    CAMERA_RATE_PER_ROBOT,
    QUERY_RATE_PER_ROBOT,
    WorldConfig,
    WorldServer,
)
from world.sim import ALIVE, Simulation

KEYS = Keys("guards")


@dataclass
class Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


class Message:
    """What the handlers read of a zenoh Query or Sample."""

    def __init__(self, key_expr: str, payload: Payload | None, kind: Any = None) -> None:
        self.key_expr, self.payload = key_expr, payload
        self.kind = zenoh.SampleKind.PUT if kind is None else kind


def bare_server() -> WorldServer:
    sim = Simulation(Scenario(noise=NoiseModel.off()))
    sim.spawn(1, Pose(1.0, 1.0, 0.0))
    world = WorldServer(sim, KEYS, None, WorldConfig())  # type: ignore[arg-type]
    world.live_tokens.add(1)
    return world


def ack(world: WorldServer, rid: int, seq: int) -> None:
    body = {"seq": seq, "next_t": None}
    world._on_ack(Message(KEYS.ack(rid), Payload(dumps(body))))  # type: ignore[arg-type]


@pytest.fixture
def parsed(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts the payloads the server parses."""
    calls: list[int] = []
    real = server_module.loads

    def counting(data: bytes, *args: Any) -> dict[str, Any]:
        calls.append(len(data))
        return real(data, *args)

    monkeypatch.setattr(server_module, "loads", counting)
    return calls


@pytest.mark.parametrize(
    ("key", "budget"),
    [
        (KEYS.drive(1), QUERY_RATE_PER_ROBOT),
        (KEYS.sensor(1, "psd"), QUERY_RATE_PER_ROBOT),
        (KEYS.sensor(1, "camera"), CAMERA_RATE_PER_ROBOT),
    ],
)
def test_a_query_flood_is_refused_before_parsing(key: str, budget: float, parsed: list) -> None:
    world = bare_server()
    flood = int(budget * 1.5)
    errors = []
    handler: Any = world._on_drive if key.endswith("drive") else world._on_sensor
    for _ in range(flood):
        try:
            handler(Message(key, Payload(b"not json")))
        except server_module.PayloadError as exc:
            errors.append(str(exc))
    refused = [e for e in errors if "exceeds" in e]
    assert len(refused) >= flood - budget - budget * 0.2, "the budget holds (refill is slow)"
    assert len(parsed) <= budget * 1.2, "a refused request is never parsed"
    assert any(f"{budget:.0f}" in e for e in refused)


def test_camera_queries_have_a_budget_of_their_own() -> None:
    world = bare_server()
    good: dict[str, object] = {}
    camera, psd = KEYS.sensor(1, "camera"), KEYS.sensor(1, "psd")
    for _ in range(int(CAMERA_RATE_PER_ROBOT * 1.3)):
        try:
            world._on_sensor(Message(camera, Payload(dumps(good))))  # type: ignore[arg-type]
        except server_module.PayloadError:
            break
    else:
        pytest.fail("the camera budget never ran out")
    # The other sensors still answer: the camera spent its own budget only.
    reply = world._on_sensor(Message(psd, Payload(dumps(good))))  # type: ignore[arg-type]
    assert isinstance(reply, dict) and "front" in reply


def test_an_ack_flood_is_dropped_before_parsing(parsed: list) -> None:
    world = bare_server()
    flood = int(ACK_RATE_PER_ROBOT * 1.5)
    for _ in range(flood):
        world._on_ack(Message(KEYS.ack(1), Payload(b"{bad")))  # type: ignore[arg-type]
    assert world.rejections.counts["ack"] == flood
    assert len(parsed) <= ACK_RATE_PER_ROBOT * 1.2
    # Another robot's budget is untouched.
    world.sim.spawn(2, Pose(0.5, 0.5, 0.0))
    ack(world, 2, world.seq)
    assert len(parsed) <= ACK_RATE_PER_ROBOT * 1.2 + 1 and world.rejections.counts["ack"] == flood


def test_a_straggler_rejoins_only_by_acking_the_current_round() -> None:
    world = bare_server()
    world.seq = 40
    world.stragglers.add(1)
    for stale in (0, 39, 41, 2**40):
        ack(world, 1, stale)
        assert 1 in world.stragglers, f"an ack of round {stale} in round 40"
    ack(world, 1, 40)
    assert 1 not in world.stragglers
    assert world.sim.record(1).status == ALIVE


def test_warnings_about_one_peer_are_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    """A robot whose token flaps logs one `token gone` line, not one per flap."""
    world = bare_server()
    world.sim.spawn(2, Pose(0.5, 0.5, 0.0))
    world.live_tokens.add(2)
    with caplog.at_level(logging.INFO, "swarm.world"):
        for _ in range(50):
            for rid in (1, 2):
                world._on_token(Message(KEYS.alive(rid), None, zenoh.SampleKind.DELETE))  # type: ignore[arg-type]
                world._on_token(Message(KEYS.alive(rid), None, zenoh.SampleKind.PUT))  # type: ignore[arg-type]
                world._revive(rid, "robot_revived")
    lines = [r.getMessage() for r in caplog.records]
    for rid in (1, 2):
        assert sum(f"robot {rid}: liveliness token gone" in m for m in lines) == 1, lines
        assert sum(f"robot {rid}: robot revived" in m for m in lines) == 1, lines


def test_the_limiter_reports_what_it_held_back(caplog: pytest.LogCaptureFixture) -> None:
    limiter = LogLimiter(logging.getLogger("swarm.test"), interval=0.0)
    limiter.interval = 3600.0
    with caplog.at_level(logging.WARNING, "swarm.test"):
        assert limiter.warning("a", "peer %s", "a")
        assert not limiter.warning("a", "peer %s", "a")
        assert not limiter.warning("a", "peer %s", "a")
        assert limiter.warning("b", "peer %s", "b"), "another peer is not held back"
        limiter.interval = 0.0
        assert limiter.warning("a", "peer %s", "a")
    assert [r.getMessage() for r in caplog.records] == [
        "peer a",
        "peer b",
        "peer a (2 more since the last report)",
    ]
