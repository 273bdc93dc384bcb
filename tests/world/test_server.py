"""The world server over Zenoh on loopback: registration, drive, trust, admin, lockstep,
checkpoint and resume.  Every world runs in-process, on the test's event loop.

Who may send on a robot's keys or call admin operations is the router's access policy
(world/security.py; tests/security), not a secret in the payload: an in-process world has
no router, so these tests check what the world itself still refuses."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import (
    ReplyError,
    RobotClient,
    RunningWorld,
    Watch,
    ask_json,
    assert_steady,
    wait_until,
)
from world import checkpoint
from world.model import NoiseModel, Scenario
from world.protocol import dumps
from world.sim import ALIVE, INERT

WorldFactory = Callable[..., Awaitable[RunningWorld]]
EMPTY = Scenario(noise=NoiseModel.off())
"""A 2 x 2 m arena without cubes, so nothing gets in a test robot's way."""


def robot_in(truth: dict[str, Any], robot_id: int) -> dict[str, Any] | None:
    return next((r for r in truth["robots"] if r["id"] == robot_id), None)


async def test_registered_body_appears_in_truth(world: RunningWorld) -> None:
    c = world.client()
    truth, events = Watch(c, world.keys.truth), Watch(c, world.keys.events)
    async with RobotClient(c, world.keys, 3) as robot:
        reply = await robot.register(pose=[0.5, 0.6, 0.25])
        assert reply["ok"] and reply["id"] == 3 and "secret" not in reply
        assert reply["mode"] == "lockstep" and reply["instance"] == world.server.instance
        # Robots bound the lockstep clock's step by it (robotics/timer.py `_plausible`).
        assert reply["max_skip"] == world.server.config.max_skip
        msg = await truth.wait_for(lambda m: robot_in(m, 3) is not None)
        body = robot_in(msg, 3)
        assert body is not None and body["status"] == ALIVE
        assert body["pose"] == pytest.approx([0.5, 0.6, 0.25], abs=1e-6)
        await events.wait_for(lambda e: e["event"] == "robot_joined" and e.get("id") == 3)
        status = await world.admin(c, "status")
        assert {"id": 3, "status": ALIVE, "token": True} in status["robots"]


async def test_drive_straight_in_lockstep_moves_the_body_within_1cm(
    world_factory: WorldFactory,
) -> None:
    world = await world_factory(EMPTY)
    c = world.client()
    truth = Watch(c, world.keys.truth)
    async with RobotClient(c, world.keys, 1) as robot:
        await robot.register(pose=[1.0, 1.0, 0.0])
        state = await robot.drive("straight", distance=0.5, speed=0.3)
        assert not state["done"] and state["remaining"] == pytest.approx(0.5)
        done = await robot.wait_done()
        assert robot.acked > 0, "the world advanced through lockstep rounds"
        msg = await truth.wait_for(lambda m: m["t"] > done["t"])
        body = robot_in(msg, 1)
        assert body is not None
        x, y, theta = body["pose"]
        assert math.hypot(x - 1.5, y - 1.0) < 0.01
        assert abs(theta) < math.radians(0.5)
        odo = await robot.sensor("odometry")
        assert odo["x"] == pytest.approx(0.5, abs=0.01) and odo["y"] == pytest.approx(0, abs=0.01)
        # The remaining sensors answer with well-formed values.
        psd = await robot.sensor("psd")
        assert psd["front"] == pytest.approx(2.0 - 1.5 - 0.06, abs=0.01)
        assert not (await robot.sensor("stall"))["stalled"]
        assert (await robot.sensor("compass"))["heading"] == pytest.approx(0.0, abs=0.01)
        state = await robot.sensor("state")
        assert state["done"] and set(state["psd"]) == {"front", "left", "right"}
        frame = await robot.camera()
        assert frame.shape == (60, 80, 3)


async def test_requests_no_live_body_can_answer_are_refused(world_factory: WorldFactory) -> None:
    """Unknown ids, malformed requests and acks, and the inert body of a process that is
    gone: each is an error reply or a counted rejection, and moves nothing."""
    world = await world_factory(EMPTY)
    c = world.client()
    async with RobotClient(c, world.keys, 1) as robot:
        await robot.register(pose=[0.5, 1.0, 0.0])
        rejected = world.server.rejections.total
        with pytest.raises(ReplyError) as err:
            await ask_json(c, world.keys.drive(2), {"cmd": "speed", "v": 0.3, "w": 0.0})
        assert err.value.error == "UnknownRobotError"  # no such body
        for name in ("psd", "camera", "odometry", "state"):
            with pytest.raises(ReplyError, match="UnknownRobotError"):
                await ask_json(c, world.keys.sensor(2, name), {})
        with pytest.raises(ReplyError, match="PayloadError"):
            await ask_json(c, world.keys.drive(1), {})  # no cmd at all
        with pytest.raises(ReplyError, match="PayloadError"):
            await ask_json(c, world.keys.drive(1), {"cmd": "fly", "v": 0.3})
        # Acks of a body that does not exist, or without a round, are counted as rejections.
        c.put(world.keys.ack(2), dumps({"seq": world.server.seq}))
        c.put(world.keys.ack(1), dumps({"next_t": None}))
        await wait_until(lambda: world.server.rejections.total >= rejected + 9)
        assert world.server.rejections.counts["ack"] == 2
        assert 2 not in world.sim.robots
        state = await robot.drive("state")
        assert state["v"] == 0.0 and state["pose"] == [0.0, 0.0, 0.0]
        assert world.sim.arena.robot_pose(1).x == pytest.approx(0.5, abs=1e-9)
        # The process is gone (its token with it): nobody drives or reads its inert body.
        robot.drop_token()
        await wait_until(lambda: world.sim.record(1).status == INERT)
        with pytest.raises(ReplyError, match="AuthError"):
            await ask_json(c, world.keys.drive(1), {"cmd": "speed", "v": 0.3, "w": 0.0})
        with pytest.raises(ReplyError, match="AuthError"):
            await ask_json(c, world.keys.sensor(1, "psd"), {})
        assert world.sim.record(1).status == INERT
        assert world.sim.record(1).controller.v_target == 0.0


async def test_a_second_process_cannot_register_a_live_id(world: RunningWorld) -> None:
    """A live body is re-registered only by the process that holds it, known by the claim
    it sent (its reply was lost); a second process started with the same id is refused,
    whatever claim it sends."""
    owner_session, intruder_session = world.client(), world.client()
    events = Watch(owner_session, world.keys.events)
    async with (
        RobotClient(owner_session, world.keys, 2) as owner,
        RobotClient(intruder_session, world.keys, 2) as intruder,
    ):
        await owner.register(pose=[0.4, 0.4, 0.0])
        pose = world.sim.arena.robot_pose(2).as_list()
        for claim in (None, "", owner.claim[:15], owner.claim + "x", owner.claim.upper() + "!"):
            with pytest.raises(ReplyError, match="live in another process") as err:
                await intruder.register(claim=claim, retry=False)
            assert err.value.error == "AuthError"
        assert not intruder.registered
        assert (await owner.drive("state"))["done"]
        # The refusals changed nothing: the owner still holds the id and asks again.
        again = await owner.register(retry=False)
        assert again["ok"] and again["instance"] == world.server.instance
        await events.wait_for(lambda e: e["event"] == "robot_reclaimed" and e.get("id") == 2)
        assert world.sim.record(2).status == ALIVE
        assert world.sim.arena.robot_pose(2).as_list() == pytest.approx(pose, abs=1e-9)
        assert not [e for e in events.messages if e["event"] == "robot_joined" and e.get("id") != 2]


async def test_a_claim_too_short_to_tell_processes_apart_holds_nothing(
    world: RunningWorld,
) -> None:
    """A process that sent no claim (or one under 16 characters) cannot be told from
    another: while its body is live, nobody registers the id again, not even with its claim."""
    c = world.client()
    async with RobotClient(c, world.keys, 4) as robot:
        await robot.register(claim="short")
        for claim in ("short", ""):
            with pytest.raises(ReplyError, match="live in another process"):
                await robot.register(claim=claim, retry=False)
        assert world.sim.record(4).status == ALIVE


async def test_an_inert_body_is_reclaimed_by_the_next_registration(world: RunningWorld) -> None:
    """When its process is gone, the body is the id's again: the next process to register
    it (a restart, with a new claim) gets the same body; the old claim then holds nothing."""
    c = world.client()
    events = Watch(c, world.keys.events)
    async with RobotClient(c, world.keys, 3) as old:
        await old.register(pose=[1.5, 0.5, 1.0])
        old.drop_token()
        await events.wait_for(lambda e: e["event"] == "robot_dead" and e.get("id") == 3)
        assert world.sim.record(3).status == INERT
        odometry = world.sim.odometry(3)
        async with RobotClient(world.client(), world.keys, 3) as new:
            reply = await new.register(pose=[0.3, 0.3, 0.0], retry=True)
            assert reply["ok"] and reply["odometry"] == pytest.approx(list(odometry))
            await events.wait_for(lambda e: e["event"] == "robot_reclaimed" and e.get("id") == 3)
            assert world.sim.record(3).status == ALIVE
            # The same body, where it stood: a reclaim ignores the requested pose.
            pose = world.sim.arena.robot_pose(3)
            assert (pose.x, pose.y, pose.theta) == pytest.approx((1.5, 0.5, 1.0), abs=1e-6)
            assert (await new.drive("state"))["done"]
            # The old process, back with its token and claim, finds the body live again.
            old.start()
            await wait_until(lambda: 3 in world.server.live_tokens)
            with pytest.raises(ReplyError, match="live in another process"):
                await old.register(retry=False)
        joined = [e for e in events.messages if e["event"] == "robot_joined" and e.get("id") == 3]
        assert len(joined) == 1, "one body, never a second"


async def test_registration_needs_a_liveliness_token(world: RunningWorld) -> None:
    c = world.client()
    await world.admin(c, "status")  # the world's queryables are known here
    with pytest.raises(ReplyError, match="no liveliness token"):
        await ask_json(c, world.keys.register(7), {})
    assert 7 not in world.sim.robots


async def test_a_look_alike_key_does_not_alias_a_live_robot(world: RunningWorld) -> None:
    """int() reads " 1" or "01" as 1; the world must not take such keys for robot 1."""
    c, evil = world.client(), world.client()
    async with RobotClient(c, world.keys, 1) as robot:
        await robot.register()
        rejected = world.server.rejections.counts["liveliness"]
        for alias in (" 1", "1 ", "01", "+1", "\uff11"):
            token = evil.liveliness().declare_token(world.keys.alive(alias))
            token.undeclare()  # a DELETE for "robot 1" if the alias were taken for it
            with pytest.raises(ReplyError, match="PayloadError"):
                await ask_json(evil, world.keys.register(alias), {})
            with pytest.raises(ReplyError, match="PayloadError"):
                await ask_json(evil, world.keys.sensor(alias, "psd"), {})
        await wait_until(lambda: world.server.rejections.counts["liveliness"] >= rejected + 10)
        assert world.sim.record(1).status == ALIVE
        assert (await robot.drive("state"))["done"]


@pytest.mark.parametrize(
    ("key", "payload", "error"),
    [
        # Non-ASCII and lone-surrogate claims for a live id are refused, never a crash.
        ("register", {"claim": "\u00e9" * 32}, "AuthError"),
        ("register", {"claim": "\ud800" * 16}, "AuthError"),
        ("register", {"claim": 12345678901234567890}, "PayloadError"),
        ("register", {"claim": "c" * 129}, "PayloadError"),
        ("drive", {"cmd": "speed", "v": 10**400, "w": 0}, "PayloadError"),
        ("drive", {"cmd": "speed", "v": "NaN", "w": 0}, "PayloadError"),
        ("drive", b'{"cmd": "speed", "v": NaN, "w": 0}', "PayloadError"),
        ("admin", {"seed": "\u00e9"}, "PayloadError"),
        ("admin", b'{"seed": ' + b"1" * 5000 + b"}", "PayloadError"),
        ("sensor", b"\xff\xfe{}", "PayloadError"),
        ("sensor", b"[]", "PayloadError"),
    ],
)
async def test_malformed_input_is_an_error_reply_not_an_internal_error(
    world: RunningWorld,
    caplog: pytest.LogCaptureFixture,
    key: str,
    payload: dict[str, Any] | bytes,
    error: str,
) -> None:
    c = world.client()
    async with RobotClient(c, world.keys, 1) as robot:
        await robot.register()
        target = {
            "register": world.keys.register(1),
            "drive": world.keys.drive(1),
            "sensor": world.keys.sensor(1, "odometry"),
            "admin": world.keys.admin("reset"),
        }[key]
        rejected = world.server.rejections.total
        with pytest.raises(ReplyError) as err:
            await ask_json(c, target, payload)
        assert err.value.error == error, err.value.message
        assert world.server.rejections.total == rejected + 1
        # An ack carrying the same garbage is counted too, and nothing escapes into the loop.
        ack = dumps({"seq": "\u00e9"}) if key != "drive" else b'{"next_t": 1e400, "seq": 1}'
        c.put(world.keys.ack(1), ack)
        await wait_until(lambda: world.server.rejections.counts["ack"] >= 1)
        assert world.sim.record(1).status == ALIVE
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


BAD_ADMIN_OPS: list[tuple[str, dict[str, Any]]] = [
    ("pause_at", {}),
    ("pause_at", {"t": -1.0}),
    ("pause_at", {"t": "soon"}),
    ("speed", {}),
    ("speed", {"speed": 0.0}),
    ("speed", {"speed": "fast"}),
    ("add_cubes", {}),
    ("add_cubes", {"poses": [[1.0, 1.0, 0.0], [5.0, 5.0, 0.0]]}),  # one outside: none added
    ("remove_cubes", {"indices": [0, 99]}),  # one out of range: none removed
    ("remove_cubes", {"indices": [True]}),
    ("reset", {}),
    ("reset", {"seed": -1}),
    ("reset", {"seed": 3, "cubes": 5000}),
    ("checkpoint", {}),  # no path given and none configured
    ("checkpoint", {"path": 7}),
    ("snapshot", {}),
    ("snapshot", {"path": ["x"]}),
    ("explode", {}),
]


async def test_admin_operations_with_bad_fields_change_nothing(
    world: RunningWorld, tmp_path: Path
) -> None:
    """Who may call admin operations is the router's policy (tests/security); the world
    validates every field before it acts, so a bad request is refused whole."""
    c = world.client()
    before = world.sim.truth()
    rejected = world.server.rejections.total
    for op, args in BAD_ADMIN_OPS:
        with pytest.raises(ReplyError) as err:
            await world.admin(c, op, **args)
        assert err.value.error == "PayloadError", (op, args, err.value.message)
    assert world.sim.truth()["cubes"] == before["cubes"]
    assert not any(tmp_path.iterdir()), "nothing was written"
    status = await world.admin(c, "status")
    assert not status["paused"] and status["speed"] == 1.0
    assert status["rejected_total"] == rejected + len(BAD_ADMIN_OPS)


async def test_admin_operations_work(world_factory: WorldFactory, tmp_path: Path) -> None:
    world = await world_factory(out_dir=str(tmp_path))
    c = world.client()
    truth = Watch(c, world.keys.truth)
    clock = Watch(c, world.keys.clock)
    status = await world.admin(c, "status")
    assert status["cubes"] == 5 and status["mode"] == "lockstep"

    paused = await world.admin(c, "pause")
    assert paused["ok"] and paused["paused"]
    await clock.wait_for(lambda m: m["paused"])
    t_paused = await assert_steady(lambda: world.sim.t)
    assert (await world.admin(c, "status"))["t"] == t_paused
    resumed = await world.admin(c, "resume")
    assert not resumed["paused"]
    await clock.wait_for(lambda m: not m["paused"] and m["t"] > t_paused)

    assert (await world.admin(c, "speed", speed=4.0))["speed"] == 4.0
    with pytest.raises(ReplyError, match="PayloadError"):
        await world.admin(c, "speed", speed=0.0)

    added = await world.admin(c, "add_cubes", poses=[[0.3, 0.3, 0.0], [1.7, 1.7, 1.0]])
    assert added["cubes"] == 7
    msg = await truth.wait_for(lambda m: len(m["cubes"]) == 7)
    assert [0.3, 0.3, 0.0] in msg["cubes"] and [1.7, 1.7, 1.0] in msg["cubes"]
    with pytest.raises(ReplyError, match="PayloadError"):
        await world.admin(c, "add_cubes", poses=[[5.0, 5.0, 0.0]])  # outside the arena

    removed = await world.admin(c, "remove_cubes", indices=[5, 6])
    assert removed["cubes"] == 5
    with pytest.raises(ReplyError, match="PayloadError"):
        await world.admin(c, "remove_cubes", indices=[5])

    reset = await world.admin(c, "reset", seed=11, cubes=12)
    assert reset["cubes"] == 12
    msg = await truth.wait_for(lambda m: len(m["cubes"]) == 12)

    path = tmp_path / "ckpt.json"
    saved = await world.admin(c, "checkpoint", path=path.name)
    assert saved["ok"] and Path(saved["path"]) == path and path.is_file()
    assert len(checkpoint.load(path).arena.cubes) == 12

    png = tmp_path / "snap.png"
    assert (await world.admin(c, "snapshot", path=png.name))["ok"] and png.stat().st_size > 0

    with pytest.raises(ReplyError, match="unknown admin operation"):
        await world.admin(c, "explode")


async def test_pause_at_stops_the_lockstep_clock_exactly_there(world_factory: WorldFactory) -> None:
    """A robot asking for a far tick lets the world skip ahead; `pause_at` still stops the
    clock on the step it names, never past it, and `resume` goes on from there."""
    world = await world_factory(EMPTY, straggler_timeout=30.0, max_skip=2.0)
    c = world.client()
    events = Watch(c, world.keys.events)
    async with RobotClient(c, world.keys, 1, next_t=lambda clock: clock["t"] + 1.5) as robot:
        await robot.register(pose=[1.0, 1.0, 0.0])
        await robot.wait_clock(lambda clock: clock["t"] > 0.0)
        stop = round(world.sim.t + 2.345, 6)
        reply = await world.admin(c, "pause_at", t=stop)
        assert reply["ok"] and not reply["paused"]
        event = await events.wait_for(lambda e: e["event"] == "paused_at")
        expected = math.ceil(stop / world.sim.dt - 1e-6) * world.sim.dt
        assert event["detail"]["t"] == pytest.approx(expected, abs=1e-9)
        assert await assert_steady(lambda: world.sim.t) == pytest.approx(expected, abs=1e-9)
        assert (await world.admin(c, "status"))["paused"]
        # The paused time is a tick of its own: once the robot has acked it, it is at rest.
        await wait_until(lambda: world.server.status()["quiescent"])
        assert robot.clocks[-1]["paused"] and robot.clocks[-1]["t"] == pytest.approx(expected)
        await world.admin(c, "resume")
        await robot.wait_clock(lambda clock: clock["t"] > expected + 1.0 and not clock["paused"])
        # A time already passed pauses at once.
        passed = await world.admin(c, "pause_at", t=0.0)
        assert passed["paused"]
        with pytest.raises(ReplyError, match="PayloadError"):
            await world.admin(c, "pause_at", t=-1.0)
        with pytest.raises(ReplyError, match="PayloadError"):
            await world.admin(c, "pause_at", t="soon")
        with pytest.raises(ReplyError, match="PayloadError"):
            await world.admin(c, "pause_at")


async def test_pause_does_not_cut_a_lockstep_round_short(world_factory: WorldFactory) -> None:
    """A robot in the middle of its tick must not see time move under it on pause."""
    world = await world_factory(EMPTY, straggler_timeout=30.0)
    c = world.client()
    async with RobotClient(c, world.keys, 1) as robot:
        await robot.register(pose=[1.0, 1.0, 0.0])
        robot.acking = False
        server = world.server
        seq = server.seq
        # A round that began after the robot stopped acking waits for it; the ack of an
        # earlier round may still be on its way, and would end that round (under load).
        await wait_until(
            lambda: server.seq > seq and 1 in server._expected and 1 not in server._acks
        )
        t0 = world.sim.t
        await world.admin(c, "pause")
        assert await assert_steady(lambda: world.sim.t) == t0
        robot.acking = True
        await world.admin(c, "resume")
        await robot.wait_clock(lambda clock: clock["t"] > t0 and not clock["paused"])


async def test_hung_robot_is_skipped_after_the_straggler_timeout(
    world_factory: WorldFactory,
) -> None:
    timeout = 0.3
    world = await world_factory(EMPTY, straggler_timeout=timeout)
    c = world.client()
    events = Watch(c, world.keys.events)
    async with RobotClient(c, world.keys, 1) as good, RobotClient(c, world.keys, 2) as hung:
        await good.register(pose=[0.5, 0.5, 0.0])
        await hung.register(pose=[1.5, 1.5, 0.0])
        await good.drive("speed", v=0.2, w=0.0)
        hung.acking = False
        t_hang = time.monotonic()
        event = await events.wait_for(lambda e: e["event"] == "straggler" and e.get("id") == 2)
        waited = time.monotonic() - t_hang
        assert timeout * 0.9 <= waited < timeout + 5.0
        t_skip = world.sim.t
        # Later rounds no longer wait for the straggler: 20 rounds of max_skip take far less
        # than the 20 x 0.3 s they would if each still waited for it.
        clock = await good.wait_clock(lambda m: m["t"] >= t_skip + 5.0, timeout=4.0)
        assert clock["seq"] > event["detail"]["seq"]
        assert 2 in world.server.stragglers
        assert world.sim.arena.robot_pose(1).x > 0.5 + 0.2
        metrics = Watch(c, world.keys.metrics)
        m = await metrics.wait_for(lambda m: m["straggler_events"] >= 1)
        assert m["stragglers"] == [2]
        # The hung robot comes back: it is expected again.
        hung.acking = True
        await events.wait_for(lambda e: e["event"] == "straggler_rejoined" and e.get("id") == 2)
        assert 2 not in world.server.stragglers
        assert world.sim.record(2).status == ALIVE


async def test_remove_dead_takes_a_dead_body_out_after_the_grace(
    world_factory: WorldFactory,
) -> None:
    """`--remove-dead`: the body of a robot whose token went leaves the arena after the
    grace; until then it stands inert, and a live robot's body stays."""
    grace = 0.5
    world = await world_factory(EMPTY, remove_dead=True, remove_grace_s=grace)
    c = world.client()
    events = Watch(c, world.keys.events)
    async with RobotClient(c, world.keys, 1) as stays, RobotClient(c, world.keys, 2) as dies:
        await stays.register(pose=[0.5, 0.5, 0.0])
        await dies.register(pose=[1.5, 1.5, 0.0])
        dies.drop_token()
        t_drop = time.monotonic()
        await events.wait_for(lambda e: e["event"] == "robot_dead" and e.get("id") == 2)
        if time.monotonic() - t_drop < grace * 0.8:
            assert world.sim.record(2).status == INERT, "inert during the grace"
        await events.wait_for(lambda e: e["event"] == "robot_removed" and e.get("id") == 2)
        assert time.monotonic() - t_drop >= grace * 0.9
        assert 2 not in world.sim.robots
        assert 2 not in world.sim.arena.robots, "and out of the physics"
        assert world.sim.record(1).status == ALIVE
        truth = Watch(c, world.keys.truth)
        msg = await truth.wait_for(lambda m: robot_in(m, 1) is not None)
        assert robot_in(msg, 2) is None


@pytest.mark.parametrize(
    ("request_dt", "max_skip", "expected_jump"),
    [(1.0, 2.0, 1.0), (0.333, 2.0, 0.34), (5.0, 1.5, 1.5), (0.001, 2.0, 0.01)],
)
async def test_next_t_makes_the_world_skip_ahead_in_one_round(
    world_factory: WorldFactory, request_dt: float, max_skip: float, expected_jump: float
) -> None:
    world = await world_factory(EMPTY, max_skip=max_skip)
    c = world.client()
    clock = Watch(c, world.keys.clock)
    requested: dict[int, float] = {}

    def next_t(tick: dict[str, Any]) -> float:
        requested[tick["seq"]] = tick["t"]
        return tick["t"] + request_dt

    async with RobotClient(c, world.keys, 1, next_t=next_t) as robot:
        await robot.register()
        seq0 = world.server.seq + 1  # the first round that expects this robot
        await clock.wait_for(lambda m: m["seq"] >= seq0 + 4)
        by_seq = {m["seq"]: m["t"] for m in clock.messages}
        for seq in range(seq0, seq0 + 4):
            assert seq in requested, "the robot acked every round"
            assert by_seq[seq + 1] - by_seq[seq] == pytest.approx(expected_jump, abs=1e-6)


async def test_checkpoint_load_and_resume(world_factory: WorldFactory, tmp_path: Path) -> None:
    world = await world_factory(out_dir=str(tmp_path))  # 5 seeded cubes
    c = world.client()
    path = tmp_path / "world.json"
    async with RobotClient(c, world.keys, 4) as robot, RobotClient(c, world.keys, 5) as other:
        await robot.register(pose=[0.2, 0.2, 0.5])
        await other.register(pose=[1.8, 0.2, 2.0])
        await robot.drive("curve", distance=0.3, angle=1.0, speed=0.3)
        await robot.wait_done()
        await world.admin(c, "add_cubes", poses=[[1.0, 1.9, 0.1]])
        await world.admin(c, "pause")
        saved = await world.admin(c, "checkpoint", path=path.name)
        odometry = await robot.sensor("odometry")
        assert saved["t"] == world.sim.t
        live = world.sim
        loaded = checkpoint.load(path)
        assert loaded.t == live.t and loaded.dt == live.dt
        assert len(loaded.arena.cubes) == len(live.arena.cubes) == 6
        for a, b in zip(loaded.arena.cube_poses(), live.arena.cube_poses(), strict=True):
            assert a.as_list() == pytest.approx(b.as_list(), abs=1e-9)
        assert sorted(loaded.robots) == sorted(live.robots) == [4, 5]
        for rid in (4, 5):
            assert loaded.arena.robot_pose(rid).as_list() == pytest.approx(
                live.arena.robot_pose(rid).as_list(), abs=1e-9
            )
            assert loaded.odometry(rid) == pytest.approx(live.odometry(rid), abs=1e-9)
            assert loaded.robots[rid].deaths == live.robots[rid].deaths
            assert loaded.robots[rid].hue == live.robots[rid].hue
            assert loaded.robots[rid].status == INERT, "nobody drives a resumed body yet"
    await world.stop()

    # The world restarts from the file; the robot process comes back (a new claim: the
    # file holds none) and reclaims its inert body.
    resumed = await world_factory(sim=checkpoint.load(path))
    c2 = resumed.client()
    events = Watch(c2, resumed.keys.events)
    async with RobotClient(c2, resumed.keys, 4) as back:
        reply = await back.register()
        assert "secret" not in reply and reply["instance"] == resumed.server.instance
        assert reply["t"] >= saved["t"]
        assert reply["odometry"] == pytest.approx([odometry["x"], odometry["y"], odometry["theta"]])
        await events.wait_for(lambda e: e["event"] == "robot_reclaimed" and e.get("id") == 4)
        assert resumed.sim.record(4).status == ALIVE
        assert resumed.sim.record(5).status == INERT
        start = resumed.sim.arena.robot_pose(4)
        await back.drive("straight", distance=0.1, speed=0.2)
        await back.wait_done()
        moved = resumed.sim.arena.robot_pose(4)
        assert math.hypot(moved.x - start.x, moved.y - start.y) == pytest.approx(0.1, abs=0.01)


async def test_a_resumed_body_is_reclaimed_by_the_first_process_to_register_it(
    world_factory: WorldFactory, tmp_path: Path
) -> None:
    """A checkpoint holds no credential: any process registering the id reclaims the inert
    body where it stood; once it is live, a second process is refused."""
    world = await world_factory(EMPTY, out_dir=str(tmp_path))
    c = world.client()
    path = tmp_path / "world.json"
    async with RobotClient(c, world.keys, 1) as robot:
        await robot.register(pose=[1.0, 1.0, 0.0])
        await world.admin(c, "checkpoint", path=path.name)
        assert "secret" not in path.read_text()
        old_claim = robot.claim
    resumed = await world_factory(sim=checkpoint.load(path))
    c2 = resumed.client()
    events = Watch(c2, resumed.keys.events)
    async with (
        RobotClient(c2, resumed.keys, 1) as newcomer,
        RobotClient(resumed.client(), resumed.keys, 1) as second,
    ):
        reply = await newcomer.register(pose=[0.5, 0.5, 0.0])
        assert reply["ok"] and newcomer.claim != old_claim
        await events.wait_for(lambda e: e["event"] == "robot_reclaimed" and e.get("id") == 1)
        assert resumed.sim.record(1).status == ALIVE
        with pytest.raises(ReplyError, match="live in another process"):
            await second.register(claim=old_claim, retry=False)
        with pytest.raises(ReplyError, match="live in another process"):
            await second.register(retry=False)
        assert (await newcomer.drive("state"))["done"]
    assert resumed.sim.arena.robot_pose(1).as_list() == pytest.approx([1.0, 1.0, 0.0], abs=1e-6)
    assert not [e for e in events.messages if e["event"] == "robot_joined"]
