"""Timer: simulated seconds in both clock modes, and lockstep skipping ahead."""

from __future__ import annotations

import asyncio
import json
import time
from types import SimpleNamespace

import pytest

from robotics.timer import RESOLUTION_S, Timer
from tests.helpers import RobotClient
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import EMPTY, WAIT_S, onto_the_grid, poll
from world.protocol import Keys, dumps

PATIENT_S = 30.0
"""Straggler timeout of these worlds: on a loaded machine a robot of this test must never be
skipped, or the simulated times it asserts would shift."""


async def test_realtime_speed_10_sleep_is_a_tenth_of_wall_time(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY, mode="realtime", speed=10.0)
    d = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    async with asyncio.timeout(WAIT_S):
        await d.timer.started.wait()
    assert d.timer.mode == "realtime" and d.timer.speed == 10.0
    await onto_the_grid(d.timer)
    sim0, world0, wall0 = d.timer.now(), world.sim.t, time.monotonic()
    await d.timer.sleep(1.0)
    wall = time.monotonic() - wall0
    sim, world_sim = d.timer.now() - sim0, world.sim.t - world0
    assert 0.05 <= wall <= 3.0, f"Timer.sleep(1.0) at speed 10 took {wall:.3f} s of wall time"
    # Never early, and simulated time never runs faster than speed x wall time; a loaded
    # world may fall behind it (that is a benchmark figure, not a property to test).
    assert sim >= 1.0 - 1e-6
    assert sim <= 10.0 * wall + 0.1 + RESOLUTION_S
    assert world_sim == pytest.approx(sim, abs=0.5)


async def test_lockstep_sleep_is_exact_and_the_world_skips_ahead(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY, straggler_timeout=PATIENT_S)
    d = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    await onto_the_grid(d.timer)
    assert d.timer.mode == "lockstep"
    seq0, t0, world_t0 = world.server.seq, d.timer.now(), world.sim.t
    await d.timer.sleep(1.0)
    assert d.timer.now() - t0 == pytest.approx(1.0, abs=0.01)
    assert world.sim.t - world_t0 == pytest.approx(1.0, abs=0.01)
    rounds = world.server.seq - seq0
    assert 1 <= rounds <= 20, f"{rounds} rounds for one simulated second (100 steps)"


async def test_sleeps_end_on_the_timer_grid(world_factory, robot_factory: RobotFactory) -> None:
    world = await world_factory(EMPTY, straggler_timeout=PATIENT_S)
    d = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    for seconds in (0.0, 0.013, RESOLUTION_S, 0.37, 1.0):
        before = d.timer.now()
        await d.timer.sleep(seconds)
        after = d.timer.now()
        assert after - before >= max(seconds, d.timer.dt) - 1e-9
        assert after - before <= seconds + RESOLUTION_S + 1e-9
        ticks = after / RESOLUTION_S
        assert abs(ticks - round(ticks)) < 1e-6, f"woke at {after}, off the grid"
    assert world.sim.t == pytest.approx(d.timer.now(), abs=1e-9)


async def test_lockstep_skips_to_the_earliest_request_of_any_robot(
    world_factory, robot_factory: RobotFactory
) -> None:
    """A second robot asks for an earlier time: the world stops there, then goes on to ours."""
    world = await world_factory(EMPTY, straggler_timeout=PATIENT_S)
    d = await robot_factory(world, 1, (0.5, 0.5, 0.0))
    wake: list[float] = []
    armed = asyncio.Event()

    def next_t(clock: dict) -> float | None:
        if not armed.is_set():
            return clock["t"] + 0.01  # crawl, one step a round, until the test is ready
        if not wake:
            wake.append(round(clock["t"] + 0.33, 6))
        return wake[0] if clock["t"] < wake[0] - 1e-9 else None

    async with RobotClient(world.client(), world.keys, 2, next_t=next_t) as other:
        await other.register(pose=[1.5, 1.5, 0.0])
        await other.wait_clock(lambda c: True)
        await onto_the_grid(d.timer)  # d idled while `other` registered: its clock may lag
        t_start = d.timer.now()
        sleeper = asyncio.create_task(d.timer.sleep(1.0))
        armed.set()
        clock = await other.wait_clock(lambda c: bool(wake) and c["t"] >= wake[0] - 1e-9)
        assert clock["t"] == pytest.approx(wake[0], abs=1e-9), "the world stopped where asked"
        assert not sleeper.done()
        async with asyncio.timeout(WAIT_S):
            await sleeper
        assert d.timer.now() - t_start == pytest.approx(1.0, abs=0.011)


async def test_wait_for_times_out_in_simulated_seconds(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY, straggler_timeout=PATIENT_S)
    d = await robot_factory(world, 1, (1.0, 1.0, 0.0))
    await onto_the_grid(d.timer)
    t0 = d.timer.now()
    never = asyncio.get_running_loop().create_future()
    with pytest.raises(TimeoutError):
        await d.timer.wait_for(never, 0.5)
    assert d.timer.now() - t0 == pytest.approx(0.5, abs=0.011)
    assert never.cancelled()
    assert await d.timer.wait_for(asyncio.sleep(0, "ready"), 5.0) == "ready"
    with pytest.raises(ValueError):
        await d.timer.sleep_until(float("nan"))


# The Timer alone, fed clock messages by hand: deterministic regressions -----------------------
class FakeSample:
    def __init__(self, msg: dict) -> None:
        self.payload = self
        self._data = dumps(msg)

    def to_bytes(self) -> bytes:
        return self._data


class FakeSession:
    def __init__(self) -> None:
        self.puts: list[tuple[str, dict]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, json.loads(payload)))


def fake_timer(
    registered: bool = True, max_skip: float = 1.0
) -> tuple[Timer, FakeSession, SimpleNamespace]:
    """A Timer whose link is registered (unless told otherwise) with world run "w1", whose
    lockstep clock moves at most `max_skip` a round (the registration reply's; these tests
    feed steps of up to 0.5 s, as `swarm-world --max-skip 1` may)."""
    link = SimpleNamespace(
        robot_id=9,
        keys=Keys("unit"),
        instance="w1",
        max_skip=max_skip,
        registered=asyncio.Event(),
        in_flight=0,
        idle=asyncio.Event(),
        on_tick=lambda instance, state, frame: None,
        frame_at=None,
    )
    link.idle.set()
    if registered:
        link.registered.set()
    session = FakeSession()
    return Timer(session, link), session, link  # type: ignore[arg-type]


def tick(timer: Timer, t: float, seq: int, instance: str = "w1", mode: str = "lockstep") -> None:
    msg = {"instance": instance, "t": t, "seq": seq, "mode": mode, "speed": 1.0, "dt": 0.01}
    timer._on_clock(FakeSample(msg))


async def spin() -> None:
    for _ in range(20):
        await asyncio.sleep(0)


async def woken_by(
    timer: Timer, sleeper: asyncio.Task[None], ticks: list[tuple[float, int]], instance: str
) -> list[bool]:
    """Feed ticks (t, seq) of a world instance; whether the sleeper was done after each."""
    await spin()
    done = []
    for t, seq in ticks:
        tick(timer, t, seq, instance)
        await spin()
        done.append(sleeper.done())
    return done


async def test_first_sleep_counts_from_the_worlds_time_not_from_zero() -> None:
    """A robot joining a world at t = 500 s: its first sleep of 1 s lasts 1 s."""
    timer, _, _ = fake_timer()
    sleeper = asyncio.create_task(timer.sleep(1.0))
    woke = await woken_by(timer, sleeper, [(500.0, 1), (500.5, 2), (501.0, 3)], "w1")
    assert woke == [False, False, True], "woke at once: the deadline was taken from t = 0"


async def test_a_tick_that_overtakes_the_registration_reply_is_still_acked() -> None:
    timer, session, link = fake_timer(registered=False)
    task = asyncio.create_task(timer.run_lockstep())
    try:
        tick(timer, 2.0, 7)  # the world already expects us in round 7 ...
        await spin()
        assert session.puts == []
        link.registered.set()  # ... and our registration reply comes in just after
        async with asyncio.timeout(WAIT_S):
            while not session.puts:
                await asyncio.sleep(0.001)  # a timer wait: the robot's loop can settle
        key, ack = session.puts[0]
        assert key == Keys("unit").ack(9)
        assert ack == {"seq": 7, "next_t": None}, "an ack carries no credential"
    finally:
        task.cancel()


async def test_first_sleep_after_a_world_restart_counts_from_the_new_worlds_time() -> None:
    timer, _, link = fake_timer()
    tick(timer, 0.5, 40)
    link.instance = "w2"  # the world went away; a resumed one is at t = 2 s already
    sleeper = asyncio.create_task(timer.sleep(1.0))
    woke = await woken_by(timer, sleeper, [(2.0, 1), (2.5, 2), (3.0, 3)], "w2")
    assert woke == [False, False, True], "woke at once: the deadline was the old world's t"


async def test_the_old_worlds_last_tick_after_its_token_went_is_not_the_new_worlds_time() -> None:
    """Seen in CI: the old world's token DELETE overtook its last tick, so the tick came in
    while the robot already counted the outage.  A sleep begun in the resumed world must
    count from that world's time, not from the stale tick's."""
    timer, _, link = fake_timer()
    tick(timer, 0.3, 4)
    link.registered.clear()  # the old world's token went ...
    tick(timer, 0.35, 5)  # ... and its last tick came in after that
    link.instance = "w2"  # registered with a world resumed at t = 1 s
    link.registered.set()
    sleeper = asyncio.create_task(timer.sleep(0.5))
    woke = await woken_by(timer, sleeper, [(1.06, 97), (1.5, 98), (1.6, 99)], "w2")
    assert woke == [False, False, True], "woke at once: the deadline was the stale tick's t"


async def test_a_resumed_worlds_tick_with_an_acked_seq_is_acked_and_a_stale_one_is_not() -> None:
    """A resumed world counts its rounds afresh, so its tick may carry the seq this robot
    acked last in the old world: that tick is a new one (unacked, it costs a straggler
    timeout).  A stale tick of the old world, arriving late, is not acked to anyone."""
    timer, session, link = fake_timer()
    task = asyncio.create_task(timer.run_lockstep())
    try:
        tick(timer, 0.3, 5)
        await poll(lambda: len(session.puts) == 1)
        link.instance = "w2"
        tick(timer, 0.35, 6)  # the old world's, late
        await spin()
        tick(timer, 0.2, 5, "w2")
        await poll(lambda: len(session.puts) == 2)
        await spin()
        assert [ack["seq"] for _, ack in session.puts] == [5, 5]
    finally:
        task.cancel()


async def test_a_tick_that_runs_the_clock_back_or_too_far_ahead_is_refused() -> None:
    """Within one run of the world (one instance) its clock never goes back, and in lockstep
    it moves at most max_skip (and two steps) a round: a tick that breaks this is forged or
    corrupt.  It is a rejected clock message; the robot's time, its sleepers and its acks
    go on as if it never came."""
    timer, session, _ = fake_timer(max_skip=0.25)
    task = asyncio.create_task(timer.run_lockstep())
    rejected = timer._rejections.counts
    try:
        tick(timer, 1.0, 10)
        await poll(lambda: len(session.puts) == 1)
        sleeper = asyncio.create_task(timer.sleep(0.4))  # until t = 1.4
        await spin()
        # Back in time, by a lot or by a hair: refused, nothing acked.
        for t, seq in ((0.5, 11), (1.0 - 0.01, 12), (0.0, 13)):
            tick(timer, t, seq)
            await spin()
        assert rejected["clock"] == 3
        assert (timer.t, timer.seq) == (1.0, 10)
        # Further ahead than max_skip + 2 dt = 0.27 s in one round: refused, the sleeper
        # (due at 1.4) stays asleep, nothing acked.
        for t, seq in ((1.0 + 0.28, 14), (1.5, 15), (1e9, 16)):
            tick(timer, t, seq)
            await spin()
        assert rejected["clock"] == 6
        assert (timer.t, timer.seq) == (1.0, 10) and not sleeper.done()
        assert [ack["seq"] for _, ack in session.puts] == [10]
        # The world's real ticks are still taken: a step of max_skip, then one of 0.15 s.
        tick(timer, 1.25, 17)
        await poll(lambda: len(session.puts) == 2)
        assert not sleeper.done()
        tick(timer, 1.4, 18)
        async with asyncio.timeout(WAIT_S):
            await sleeper
        await poll(lambda: len(session.puts) == 3)
        assert [ack["seq"] for _, ack in session.puts] == [10, 17, 18]
        assert rejected["clock"] == 6 and timer.t == pytest.approx(1.4)
        # A tick of another instance (a restarted world) may start over: it is not refused.
        tick(timer, 0.2, 1, "w2")
        await spin()
        assert rejected["clock"] == 6 and timer.t == pytest.approx(0.2)
    finally:
        task.cancel()


async def test_a_realtime_tick_may_jump_ahead_but_never_back() -> None:
    """In realtime ticks go out every 50 ms of wall time at any speed, so a step has no
    upper bound; going back within one world run is still refused."""
    timer, _, _ = fake_timer(max_skip=0.25)
    tick(timer, 1.0, 1, mode="realtime")
    tick(timer, 40.0, 2, mode="realtime")
    assert timer.t == 40.0 and timer._rejections.counts["clock"] == 0
    tick(timer, 39.0, 3, mode="realtime")
    assert timer.t == 40.0 and timer._rejections.counts["clock"] == 1
