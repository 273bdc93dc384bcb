"""`swarm-robot --id auto`: the lowest free id, and the race of two robots that pick together."""

from __future__ import annotations

import asyncio
import random

import pytest
import zenoh

from clustering import main as robot_main
from robotics import autoid
from robotics.autoid import AutoId, lowest_free, run_with_auto_id
from robotics.errors import IdInUse, RegistrationError
from robotics.runtime import RobotOptions, open_devices
from tests.helpers import RunningWorld
from tests.robotics.support import WAIT_S
from world.net import NetOptions
from world.protocol import MAX_ROBOT_ID, Keys


def test_lowest_free_starts_at_one_and_fills_gaps() -> None:
    assert lowest_free(set()) == 1
    assert lowest_free({1, 2, 4}) == 3
    assert lowest_free({0, 1}) == 2
    with pytest.raises(RegistrationError):
        lowest_free(set(range(1, MAX_ROBOT_ID + 1)))


def test_delays_differ_between_processes_and_grow_after_collisions() -> None:
    a, b = AutoId(random.Random("host-a/1")), AutoId(random.Random("host-b/1"))
    assert a.delay() != b.delay()
    window = autoid.START_WINDOW_S
    assert all(0 <= a.delay() <= window for _ in range(100))
    a.attempt = 10
    delays = [a.delay() for _ in range(200)]
    assert max(delays) <= window * 16
    assert max(delays) > window * 2


def test_id_in_use_is_found_inside_task_group_errors() -> None:
    inner = IdInUse("robot id 1 is live in another process")
    nested = ExceptionGroup("outer", [ValueError("x"), ExceptionGroup("inner", [inner])])
    assert autoid._id_in_use(nested) is inner
    assert autoid._id_in_use(ExceptionGroup("g", [ValueError("x")])) is None


def test_cli_takes_auto_or_a_number_and_refuses_anything_else(
    capsys: pytest.CaptureFixture[str],
) -> None:
    parser = robot_main.build_parser()
    assert parser.parse_args(["--id", "auto"]).id is None
    assert parser.parse_args(["--id", "7"]).id == 7
    for bad in ("automatic", "-1", "x"):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(["--id", bad])
        assert exc.value.code == 2
    assert "robot id must be" in capsys.readouterr().err


async def test_retries_only_on_id_collisions() -> None:
    calls: list[int] = []

    async def collide_twice(opts: RobotOptions) -> None:
        calls.append(1)
        if len(calls) < 3:
            raise ExceptionGroup("tasks", [IdInUse("robot id 1 is live in another process")])

    auto = AutoId(random.Random(0), window_s=0.0, settle_s=0.0)
    await run_with_auto_id(RobotOptions(robot_id=0, auto_id=auto), collide_twice)
    assert len(calls) == 3 and auto.attempt == 2

    async def broken(opts: RobotOptions) -> None:
        raise RegistrationError("refused")

    with pytest.raises(RegistrationError):
        await run_with_auto_id(
            RobotOptions(robot_id=0, auto_id=AutoId(window_s=0.0, settle_s=0.0)), broken
        )

    auto = AutoId(random.Random(0), window_s=0.0, settle_s=0.0, max_attempts=2)
    calls.clear()
    with pytest.raises(ExceptionGroup):
        await run_with_auto_id(RobotOptions(robot_id=0, auto_id=auto), collide_twice)


class StaleFirstList(AutoId):
    """Both robots list the tokens before either has declared one: each first picks 1."""

    async def pick(self, session: zenoh.Session, keys: Keys) -> int:
        if self.attempt == 0:
            self.chosen = 1
            return 1
        return await super().pick(session, keys)


@pytest.mark.slow
async def test_two_robots_that_pick_the_same_id_end_with_distinct_ids(
    world: RunningWorld,
) -> None:
    taken: dict[int, int] = {}
    both = asyncio.Event()
    autos = [StaleFirstList(random.Random(i), window_s=0.05) for i in range(2)]

    async def robot(opts: RobotOptions) -> None:
        async with open_devices(opts) as devices, asyncio.TaskGroup() as tg:
            registration = tg.create_task(devices.link.keep_registered())
            lockstep = tg.create_task(devices.timer.run_lockstep())
            await devices.link.registered.wait()
            taken[id(opts.auto_id)] = devices.robot_id
            if len(taken) == 2:
                both.set()
            await both.wait()  # keep the token until the other robot has its id
            registration.cancel()
            lockstep.cancel()

    def options(auto: AutoId) -> RobotOptions:
        return RobotOptions(
            robot_id=0,
            world=world.keys.world,
            net=NetOptions(connect=(world.endpoint,)),
            connect_timeout_s=WAIT_S,
            auto_id=auto,
        )

    async with asyncio.timeout(4 * WAIT_S):
        await asyncio.gather(*(run_with_auto_id(options(a), robot) for a in autos))
    assert sorted(taken.values()) == [1, 2]
    assert sorted(a.attempt for a in autos) == [0, 1], "exactly one robot had to pick again"
