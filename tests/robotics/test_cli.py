"""`swarm-robot` on the command line: help, bad flags, a taken id, an unreachable network."""

from __future__ import annotations

import asyncio
import re

import pytest

from clustering.main import EXIT_ZENOH, build_parser
from tests.helpers import free_port
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import EMPTY, executable, poll, run_cli
from world.sim import ALIVE

pytestmark = pytest.mark.slow


async def test_help_documents_every_flag() -> None:
    done = await run_cli(executable("swarm-robot"), "--help")
    assert done.rc == 0, done.stderr
    text = " ".join(done.stdout.split())  # argparse wraps lines
    assert text.startswith("usage: swarm-robot")
    for action in build_parser()._actions:
        for flag in action.option_strings:
            assert re.search(rf"(^|[\s,\[]){re.escape(flag)}\b", text), f"{flag} not in --help"
        if action.option_strings and action.dest != "help":
            assert action.help, f"{action.option_strings} has no help text"
            first_words = " ".join(action.help.split()[:3]).split("%")[0]
            assert first_words in text, f"help of {action.option_strings} not shown"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--id", "1", "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
        ([], "the following arguments are required: --id"),
        (["--id", "abc"], "robot id must be an integer, not 'abc'"),
        (["--id", "1", "--radio-loss", "1.5"], "between 0 and 1"),
        (["--id", "1", "--strategy", "teleport"], "invalid choice: 'teleport'"),
        (["--id", "1", "--pose", "1,2"], "pose must be X,Y,THETA_DEG"),
    ],
)
async def test_bad_flags_exit_with_a_usage_message(argv: list[str], needle: str) -> None:
    done = await run_cli(executable("swarm-robot"), *argv)
    assert done.rc == 2, (done.rc, done.stderr)
    assert needle in done.stderr
    if len(argv) > 2:
        assert argv[2] in done.stderr.splitlines()[-1], "the message names the flag"
    assert "usage: swarm-robot" in done.stderr
    assert "Traceback" not in done.stderr


async def test_an_id_held_by_another_process_is_refused(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY)
    holder = await robot_factory(world, 5, (1.0, 1.0, 0.0))
    done = await run_cli(
        executable("swarm-robot"),
        "--id",
        "5",
        "--world",
        world.keys.world,
        "--connect",
        world.endpoint,
        "--connect-timeout",
        "10",
        "--autostart",
    )
    assert done.rc != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("swarm-robot: robot id 5 is") and "live" in last, done.stderr
    assert "Traceback" not in done.stderr
    # The holder keeps its body, also once the refused process and its session are gone.
    for _ in range(50):
        assert world.sim.record(5).status == ALIVE and 5 in world.server.live_tokens
        assert holder.link.registered.is_set()
        await asyncio.sleep(0.02)
    assert (await holder.drive.state()).done


async def test_unreachable_endpoint_exits_with_status_3() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nothing listens there
    done = await run_cli(
        executable("swarm-robot"), "--id", "1", "--connect", endpoint, "--connect-timeout", "2"
    )
    assert done.rc == EXIT_ZENOH == 3, (done.rc, done.stderr)
    assert f"no Zenoh peer or router reachable at {endpoint} after 2 s" in done.stderr
    assert "Traceback" not in done.stderr
    assert 2.0 <= done.wall < 15.0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["world", "speed"], "world speed needs a value"),
        (["world", "speed", "fast"], "world speed: 'fast' is not a number"),
        (["world", "pause_at", "-3"], "world pause_at: '-3' must be a non-negative number"),
        (["world", "reboot"], "invalid choice: 'reboot'"),
    ],
)
async def test_swarm_ctl_refuses_bad_world_operations_before_connecting(
    argv: list[str], needle: str
) -> None:
    done = await run_cli(executable("swarm-ctl"), *argv)
    assert done.rc == 2, (done.rc, done.stderr)
    assert needle in done.stderr and "usage: swarm-ctl" in done.stderr
    assert "Traceback" not in done.stderr


async def test_swarm_ctl_pauses_a_lockstep_world_at_a_simulated_time(world_factory) -> None:
    world = await world_factory(EMPTY, start_paused=True)
    done = await run_cli(
        executable("swarm-ctl"),
        "--world",
        world.keys.world,
        "--connect",
        world.endpoint,
        "world",
        "pause_at",
        "2.5",
    )
    assert done.rc == 0, done.stderr
    assert (await world.admin(world.client(), "resume"))["ok"]
    await poll(lambda: world.sim.t > 0 and world.server.status()["paused"], every=0.02)
    assert world.sim.t == pytest.approx(2.5)
