"""The world going away under an in-process robot, and coming back from a checkpoint."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import pytest
import zenoh

from robotics import link
from robotics.errors import WorldUnavailable
from robotics.runtime import RobotOptions, open_devices
from tests.helpers import ReplyError, RobotClient, Watch, ask_json
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import EMPTY, WAIT_S, poll, unique_world
from world import checkpoint, net
from world.protocol import Keys, dumps
from world.sim import ALIVE


async def test_devices_fail_fast_while_the_world_is_gone_then_reclaim_the_body(
    world_factory, robot_factory: RobotFactory, tmp_path: Path
) -> None:
    world = await world_factory(EMPTY, out_dir=str(tmp_path))
    d = await robot_factory(world, 3, (1.0, 1.0, 0.0))
    await d.drive.straight(0.1, 0.2)
    await d.drive.wait()
    claim, instance = d.link.claim, d.link.instance
    path = tmp_path / "ck.json"
    c = world.client()
    await world.admin(c, "checkpoint", path=path.name)
    saved_pose = world.sim.arena.robot_pose(3)

    await world.stop()
    await poll(lambda: not d.link.world_up.is_set())
    assert not d.link.registered.is_set()
    with pytest.raises(WorldUnavailable):
        await d.drive.state()
    with pytest.raises(WorldUnavailable):
        await d.psds.read()
    with pytest.raises(WorldUnavailable):
        await d.camera.frame()

    resumed = await world_factory(
        sim=checkpoint.load(path), port=world.port, world=world.keys.world
    )
    async with asyncio.timeout(WAIT_S):
        await d.link.world_up.wait()
        await d.link.registered.wait()
    assert d.link.claim == claim, "the same process, the same claim"
    assert d.link.instance == resumed.server.instance != instance
    assert list(resumed.sim.robots) == [3], "the body was reclaimed, no second one made"
    assert resumed.sim.record(3).status == ALIVE
    pose = resumed.sim.arena.robot_pose(3)
    assert (pose.x, pose.y) == pytest.approx((saved_pose.x, saved_pose.y), abs=1e-6)
    await d.drive.straight(0.1, 0.2)
    end = await d.drive.wait()
    assert end.done
    moved = resumed.sim.arena.robot_pose(3)
    assert math.hypot(moved.x - pose.x, moved.y - pose.y) == pytest.approx(0.1, abs=0.01)


class SilentWorld:
    """A stand-in world that registers robots but leaves chosen queries unanswered, as a
    world swamped by a large swarm does: Zenoh then answers "Timeout" on its behalf."""

    def __init__(
        self, port: int, keys: Keys, ignore_registrations: int = 0, garble_registrations: int = 0
    ) -> None:
        self.session = net.open_session(
            net.NetOptions(listen=(f"tcp/127.0.0.1:{port}",), connect=())
        )
        self.port, self.keys, self.ignore = port, keys, ignore_registrations
        self.garble = garble_registrations
        self.registrations = 0
        self.requests: list[dict] = []
        self.held: list[zenoh.Query] = []
        s = self.session
        self._declared = [
            s.declare_queryable(f"{keys.root}/robot/*/register", self._on_register),
            s.declare_queryable(f"{keys.root}/robot/*/drive", self.held.append),
            s.liveliness().declare_token(keys.world_alive),
        ]

    def _on_register(self, query: zenoh.Query) -> None:
        self.registrations += 1
        self.requests.append(json.loads(query.payload.to_bytes()) if query.payload else {})
        if self.registrations <= self.ignore:
            self.held.append(query)
            return
        reply = {"ok": True, "mode": "lockstep", "instance": "i", "max_skip": 0.5}
        garbled = self.registrations - self.ignore
        if garbled <= self.garble:
            # A bad clock mode, then a bad lockstep bound, then no instance, in turn.
            bad: list[dict[str, object]] = [{"mode": "sometimes"}, {"max_skip": -1}, {}]
            reply = {**reply, **bad[(garbled - 1) % 3]}
            if garbled % 3 == 0:
                del reply["instance"]
        query.reply(query.key_expr, dumps(reply))
        query.drop()

    def close(self) -> None:
        for q in self.held:
            q.drop()
        for entity in self._declared:
            entity.undeclare()
        self.session.close()


@pytest.fixture
def silent_world(free_port: int, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(link, "REQUEST_TIMEOUT_S", 0.3)
    worlds: list[SilentWorld] = []

    def make(**kwargs: int) -> SilentWorld:
        w = SilentWorld(free_port, Keys(unique_world("silent")), **kwargs)
        worlds.append(w)
        return w

    yield make
    for w in worlds:
        w.close()


def robot_of(world: SilentWorld) -> RobotOptions:
    """Robot 1, connected to the stand-in world."""
    return RobotOptions(
        robot_id=1,
        world=world.keys.world,
        net=net.NetOptions(connect=(f"tcp/127.0.0.1:{world.port}",)),
        connect_timeout_s=WAIT_S,
    )


async def test_a_world_that_does_not_answer_in_time_is_unavailable_not_a_refusal(
    silent_world,
) -> None:
    world = silent_world(ignore_registrations=2)
    async with open_devices(robot_of(world)) as d:
        async with asyncio.timeout(WAIT_S):
            await d.link.world_up.wait()
            await d.link.register()  # two timeouts, then a body: no RegistrationError
        assert world.registrations == 3 and d.link.registered.is_set()
        claims = {r.get("claim") for r in world.requests}
        assert len(claims) == 1 and len(claims.pop()) >= 16, "one claim, on every attempt"
        with pytest.raises(WorldUnavailable, match="no answer from the world"):
            await d.drive.state()


async def test_a_garbled_registration_reply_is_asked_again_not_a_crash(silent_world) -> None:
    world = silent_world(garble_registrations=3)
    async with open_devices(robot_of(world)) as d:
        async with asyncio.timeout(WAIT_S):
            await d.link.world_up.wait()
            await d.link.register()
        assert world.registrations == 4
        assert (d.link.mode, d.link.instance, d.link.max_skip) == ("lockstep", "i", 0.5)
        assert all("secret" not in r for r in world.requests), "a registration sends none"


async def test_a_registration_repeated_after_a_lost_reply_gets_the_same_body(world) -> None:
    """The world recognises the process by its claim: its registration reply was lost, it
    asks again and gets the same body; another claim (or none) is another process."""
    c = world.client()
    events = Watch(c, world.keys.events)
    async with RobotClient(c, world.keys, 8):
        async with asyncio.timeout(WAIT_S):
            while True:  # until the world has seen the token
                try:
                    first = await ask_json(c, world.keys.register(8), {"claim": "c" * 32})
                    break
                except ReplyError as exc:
                    assert "no liveliness token" in exc.message
                    await asyncio.sleep(0.02)
        again = await ask_json(c, world.keys.register(8), {"claim": "c" * 32})
        assert again["ok"] and again["instance"] == first["instance"]
        assert again["odometry"] == first["odometry"]
        await events.wait_for(lambda e: e["event"] == "robot_reclaimed" and e.get("id") == 8)
        with pytest.raises(ReplyError, match="live in another process"):
            await ask_json(c, world.keys.register(8), {"claim": "d" * 32})
        with pytest.raises(ReplyError, match="live in another process"):
            await ask_json(c, world.keys.register(8), {})
        assert world.sim.record(8).status == ALIVE
        assert len(world.sim.robots) == 1


async def test_a_behaviour_that_slept_through_an_outage_starts_over(
    world_factory, robot_factory: RobotFactory, tmp_path: Path
) -> None:
    """A resumed world holds the body stopped: the behaviour must not carry on as if its
    motion command still ran, so its next device call fails as during the outage."""
    world = await world_factory(EMPTY, out_dir=str(tmp_path))
    d = await robot_factory(world, 3, (1.0, 1.0, 0.0))
    path = tmp_path / "ck.json"
    with d.link.behaviour_scope():
        await d.drive.set_speed(0.1, 0.0)
        await world.admin(world.client(), "checkpoint", path=path.name)
        await world.stop()  # the behaviour is asleep meanwhile: no call of its fails
        await poll(lambda: not d.link.world_up.is_set())
        resumed = await world_factory(
            sim=checkpoint.load(path), port=world.port, world=world.keys.world
        )
        async with asyncio.timeout(WAIT_S):
            await d.link.registered.wait()
        assert resumed.sim.record(3).controller.v_cmd == 0.0, "held stopped after the resume"
        with pytest.raises(WorldUnavailable, match="starts over"):
            await d.psds.read()
    assert (await d.drive.state()).done  # outside any behaviour: fine
    with d.link.behaviour_scope():  # the next behaviour starts afresh
        await d.drive.set_speed(0.1, 0.0)
        t0 = resumed.sim.t
        await d.timer.sleep(0.5)  # 0.5 s of the resumed world's time, not of the old one's
        assert resumed.sim.t - t0 >= 0.5 - 1e-9
    assert resumed.sim.record(3).controller.v_cmd == pytest.approx(0.1)


async def test_a_robot_that_missed_the_world_token_finds_it_by_lookup(
    world_factory, robot_factory: RobotFactory
) -> None:
    """After a healed partition the token's PUT may not come again (seen once in CI):
    the robot looks the token up while the world seems gone, and registers again."""
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 3, (1.0, 1.0, 0.0))
    instance = d.link.instance
    assert d.link._world_sub is not None
    d.link._world_sub.undeclare()  # no PUT of the world's token can come any more
    d.link.world_up.clear()
    d.link.registered.clear()
    async with asyncio.timeout(WAIT_S):
        await d.link.world_up.wait()
        await d.link.registered.wait()
    assert d.link.instance == instance == world.server.instance
    assert list(world.sim.robots) == [3] and world.sim.record(3).status == ALIVE
    await d.drive.state()


async def test_a_token_the_world_missed_is_found_by_lookup(
    world_factory, robot_factory: RobotFactory
) -> None:
    """The world's side of the same: a partitioned robot's body went inert with its token;
    when the world never hears the token again, its lookup finds it and the robot reclaims."""
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 3, (1.0, 1.0, 0.0))
    world.server.live_tokens.discard(3)
    world.sim.make_inert(3)
    await poll(lambda: 3 in world.server.live_tokens)
    async with asyncio.timeout(WAIT_S):
        while True:
            try:
                await d.drive.stop()  # a request: a state read may come from the tick
                break
            except WorldUnavailable:
                await asyncio.sleep(0.1)
    assert world.sim.record(3).status == ALIVE
