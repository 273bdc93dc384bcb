"""Radio: robot to robot over Zenoh, with the channel model applied by the receiver.

The delivery and loss test runs three real robot processes (tests/robotics/radio_peer.py);
the others use in-process robots, each on its own Zenoh session.
"""

from __future__ import annotations

import asyncio
import json
import math

import numpy as np
import pytest
import zenoh

from robotics.errors import MessageTooLarge
from robotics.radio import RADIO_VERSION, RadioConfig
from tests.helpers import RunningWorld
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import EMPTY, WAIT_S, RecordingLauncher, poll
from world.protocol import MAX_RADIO_BYTES, dumps

LOSS, SEED, RECEIVER = 0.3, 7, 3
UNICAST, BROADCAST = 20, 200


async def matching_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher on `key` once some subscriber for it is known (nothing sent into the void)."""
    pub = session.declare_publisher(key)
    await poll(lambda: pub.matching_status.matching)
    return pub


def expected_losses(n: int, loss: float, seed: int, robot_id: int) -> int:
    """What the receiver's seeded generator decides for `n` messages (one draw each)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, robot_id, 0x4AD10]))
    return sum(rng.random() < loss for _ in range(n))


@pytest.mark.slow
async def test_unicast_broadcast_and_seeded_loss_between_robot_processes(
    world_factory,
) -> None:
    world = await world_factory(EMPTY)
    # The world runs in this process, an insecure peer on `port`: a plain-TCP launch.
    launch = RecordingLauncher(port=world.port, world_name=world.keys.world, secure=False)
    module, common = "tests.robotics.radio_peer", ["--world", world.keys.world]
    common += ["--connect", world.endpoint]
    try:
        await launch.spawn("recv 2", module, ["recv", "--id", "2", *common, "--expect", "220"])
        await launch.spawn(
            "recv 3",
            module,
            ["recv", "--id", "3", *common, "--expect", "200", "--loss", "0.3", "--seed", "7"],
        )
        await launch.spawn(
            "send 1",
            module,
            [
                "send",
                "--id",
                "1",
                *common,
                "--unicast",
                f"2:{UNICAST}",
                "--broadcast",
                str(BROADCAST),
                "--receivers",
                "2,3",
            ],
        )
        for name in ("recv 2", "recv 3", "send 1"):
            assert await launch.wait(name, timeout=WAIT_S) == 0, launch.lines.get(name)
    finally:
        await launch.shutdown()

    def report(name: str) -> dict:
        line = next(ln for ln in launch.lines[name] if ln.startswith("{"))
        return json.loads(line)

    sent = report("send 1")["stats"]
    assert sent["sent"] == UNICAST + BROADCAST
    # Robot 2, no loss: every unicast and every broadcast, each stream in order, flagged as
    # such (Zenoh orders messages per key, not across the unicast and broadcast keys).
    r2 = report("recv 2")
    assert r2["stats"]["received"] == UNICAST + BROADCAST
    assert r2["stats"].get("lost", 0) == 0
    assert [m for m in r2["got"] if m[2] == 2] == [[1, i, 2, False] for i in range(UNICAST)]
    assert [m for m in r2["got"] if m[2] == "all"] == [
        [1, i, "all", True] for i in range(BROADCAST)
    ]
    assert len(r2["got"]) == UNICAST + BROADCAST
    # Robot 3, loss 0.3 with a fixed seed: about 30% lost, exactly as its generator says;
    # it never sees robot 2's unicasts.
    r3 = report("recv 3")
    lost = r3["stats"].get("lost", 0)
    assert r3["stats"]["received"] + lost == BROADCAST
    assert 0.2 * BROADCAST <= lost <= 0.4 * BROADCAST, lost
    assert lost == expected_losses(BROADCAST, LOSS, SEED, RECEIVER)
    numbers = [n for sender, n, to, bc in r3["got"] if sender == 1 and to == "all" and bc]
    assert len(numbers) == len(r3["got"]) == BROADCAST - lost
    assert numbers == sorted(set(numbers)), "no duplicates, in order"


async def test_malformed_and_foreign_messages_are_counted_never_delivered(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    c = world.client()
    keys = world.keys

    def valid(sender: int, **over: object) -> dict:
        return {"v": RADIO_VERSION, "from": sender, "seq": 1, "t": 0.0, "body": {}, **over}

    raw: list[tuple[str, bytes]] = [
        (keys.radio(1, 7), b"\xff\xfe not json"),
        (keys.radio(1, 7), b"[1, 2, 3]"),
        (keys.radio(1, 7), dumps(valid(8))),  # sender in the payload differs from the key
        (keys.radio(1, 7), dumps(valid(7, body=[1, 2]))),
        (keys.radio(1, 7), dumps(valid(7, body="text"))),
        (keys.radio(1, 7), b'{"v": 1, "from": 7, "seq": 1, "t": NaN, "body": {}}'),
        (keys.radio(1, 7), dumps(valid(7, t=-5.0))),
        (keys.radio(1, 7), dumps(valid(7, **{"from": True}))),
        (keys.radio(1, 7), dumps(valid(7, body={"pad": "x" * MAX_RADIO_BYTES}))),
        (keys.radio(1, "abc"), dumps(valid(7))),  # no robot id in the key
        (keys.radio("all", 99999), dumps(valid(99999))),  # id out of range
    ]
    foreign: list[tuple[str, bytes]] = [
        (keys.radio(1, 7), dumps({**valid(7), "v": RADIO_VERSION + 1})),
        (keys.radio("all", 7), dumps({"hello": "from another protocol"})),
    ]
    pubs = {
        key: await matching_publisher(c, key)
        for key in (keys.radio(1, 7), keys.radio("all", 7), keys.radio(1, "abc"))
    }
    pubs[keys.radio("all", 99999)] = await matching_publisher(c, keys.radio("all", 99999))
    for key, payload in raw + foreign:
        pubs[key].put(payload)
    # A well-formed message last: once it is in, everything before it has been judged.
    pubs[keys.radio(1, 7)].put(dumps(valid(7, body={"ok": True})))
    async with asyncio.timeout(WAIT_S):
        msg = await d.radio.receive()
    assert msg is not None and msg.sender == 7 and msg.body == {"ok": True}
    assert not msg.broadcast
    assert d.radio.pending() == 0, "nothing else was delivered"
    assert await d.radio.receive(timeout=0.5) is None
    assert d.radio.stats["malformed"] == len(raw)
    assert d.radio.stats["foreign"] == len(foreign)
    assert d.radio.stats["received"] == 1


async def test_oversized_message_raises_and_sends_nothing(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY)
    rx = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    tx = await robot_factory(world, 2, register=False)  # a radio needs no body
    await matching_publisher(tx.session, world.keys.radio(1, 2))
    big = {"blob": "x" * MAX_RADIO_BYTES}
    with pytest.raises(MessageTooLarge, match=str(MAX_RADIO_BYTES)):
        tx.radio.send(1, big)
    with pytest.raises(MessageTooLarge):
        tx.radio.broadcast(big)
    assert tx.radio.stats["sent"] == 0
    # Just under the limit is fine; the receiver gets that one and nothing before it.
    envelope = len(dumps({"v": 1, "from": 2, "seq": 3, "t": tx.timer.now(), "body": {"b": ""}}))
    fits = {"b": "y" * (MAX_RADIO_BYTES - envelope - 8)}
    tx.radio.send(1, fits)
    assert tx.radio.stats["sent"] == 1
    async with asyncio.timeout(WAIT_S):
        msg = await rx.radio.receive()
    assert msg is not None and msg.body == fits
    assert rx.radio.pending() == 0 and rx.radio.stats["received"] == 1
    assert rx.radio.stats["malformed"] == 0


async def test_range_is_judged_from_true_distances(
    world_factory, robot_factory: RobotFactory
) -> None:
    # Realtime: several in-process robots share one event loop, so no lockstep here.
    world: RunningWorld = await world_factory(EMPTY, mode="realtime", speed=4.0, links_hz=20.0)
    rx = await robot_factory(world, 1, (0.5, 0.5, 0.0), RadioConfig(range_m=0.5))
    near = await robot_factory(world, 2, (0.8, 0.5, 0.0))  # 0.3 m away
    far = await robot_factory(world, 3, (0.5, 1.5, -math.pi / 2))  # 1.0 m away, facing robot 1
    await poll(lambda: len(rx.radio._distances) == 3)
    await matching_publisher(far.session, world.keys.radio(1, 3))
    await matching_publisher(near.session, world.keys.radio(1, 2))
    far.radio.send(1, {"n": "far-unicast"})
    far.radio.broadcast({"n": "far-broadcast"})
    near.radio.send(1, {"n": "near-unicast"})
    near.radio.broadcast({"n": "near-broadcast"})
    got = []
    async with asyncio.timeout(WAIT_S):
        while len(got) < 2:
            msg = await rx.radio.receive()
            assert msg is not None
            got.append((msg.sender, msg.body["n"]))
    await poll(lambda: rx.radio.stats["out_of_range"] == 2)
    assert sorted(got) == [(2, "near-broadcast"), (2, "near-unicast")]
    assert rx.radio.pending() == 0
    # The far robot drives to 0.35 m: the world's distances change, and so does the channel.
    await far.drive.straight(0.65, 0.3)
    async with asyncio.timeout(WAIT_S):
        arrived = await far.drive.wait()
    assert arrived.done and not arrived.stalled
    await poll(lambda: rx.radio._distances.get((1, 3), math.inf) < 0.4)
    far.radio.send(1, {"n": "came closer"})
    async with asyncio.timeout(WAIT_S):
        msg = await rx.radio.receive()
    assert msg is not None and (msg.sender, msg.body) == (3, {"n": "came closer"})
    assert rx.radio.stats["out_of_range"] == 2
