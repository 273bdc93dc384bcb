"""UI and keys of a real `swarm-robot` process: KEY1 starts, KEY2 pages, KEY4 stops.

The world runs in-process, so the test can read the body's drive controller directly;
the robot is a child process, pressed from outside with `swarm-ctl` and with raw puts.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from tests.helpers import RunningWorld, Watch
from tests.robotics.support import (
    EMPTY,
    RecordingLauncher,
    executable,
    poll,
    run_cli,
)
from world.protocol import dumps

pytestmark = pytest.mark.slow
RID = 4


def has_line(text: str) -> Any:
    return lambda msg: text in msg.get("lines", [])


def lcd_says(*texts: str) -> Any:
    return lambda msg: all(t in msg.get("lines", []) for t in texts)


async def test_keys_start_page_and_stop_the_robot(world_factory) -> None:
    world: RunningWorld = await world_factory(EMPTY)
    c = world.client()
    lcd = Watch(c, world.keys.lcd(RID))
    # The world runs in this process, an insecure peer on `port`: a plain-TCP launch.
    launch = RecordingLauncher(port=world.port, world_name=world.keys.world, secure=False)
    try:
        await launch.start_robot(RID, ["--pose", "1.0,1.0,0"])  # no --autostart
        await poll(lambda: RID in world.sim.robots, every=0.02)
        await lcd.wait_for(lcd_says(f"Robot {RID} [wander]", "state: stopped", "beh: -"))
        controller = world.sim.record(RID).controller
        start = world.sim.arena.robot_pose(RID)
        t0 = world.sim.t

        # Without KEY1 it stays put while simulated time goes on.
        await poll(lambda: world.sim.t >= t0 + 3.0, every=0.02)
        pose = world.sim.arena.robot_pose(RID)
        assert (pose.x, pose.y, pose.theta) == pytest.approx((start.x, start.y, start.theta))
        assert controller.v_cmd == 0.0 and controller.w_cmd == 0.0
        assert lcd.messages[-1]["lines"][1] == "state: stopped"

        # KEY1 through swarm-ctl starts the clustering (here: the wander controller).
        mark = len(lcd.messages)
        ctl = executable("swarm-ctl")
        pressed = await run_cli(
            ctl,
            "--world",
            world.keys.world,
            "--connect",
            world.endpoint,
            "key",
            "1",
            "--id",
            str(RID),
        )
        assert pressed.rc == 0, pressed.stderr
        await lcd.wait_for(lcd_says("state: running", "beh: Wanderer"), start=mark)
        await poll(
            lambda: (
                math.hypot(
                    world.sim.arena.robot_pose(RID).x - start.x,
                    world.sim.arena.robot_pose(RID).y - start.y,
                )
                > 0.05
            )
        )
        # The motors run (a turn ends with v = 0 while w ramps down, so either counts).
        await poll(
            lambda: (
                controller.segment is not None or controller.v_cmd != 0.0 or controller.w_cmd != 0.0
            )
        )
        await launch.wait_line(f"robot {RID}", "clustering started")

        # KEY2 (a raw put on the robot's key) shows the sensor page.
        key_pub = c.declare_publisher(world.keys.key(RID))
        await poll(lambda: key_pub.matching_status.matching)
        mark = len(lcd.messages)
        key_pub.put(dumps({"key": 2}))
        page = await lcd.wait_for(
            lambda m: any(ln.startswith("pose ") for ln in m.get("lines", [])), start=mark
        )
        assert any(ln.startswith("radio tx ") for ln in page["lines"])
        assert page["lines"][1] == "state: running"

        # KEY4 stops it: the motors stop and the LCD says so.
        mark = len(lcd.messages)
        key_pub.put(dumps({"key": 4}))
        await lcd.wait_for(has_line("state: stopped"), start=mark)
        await poll(lambda: controller.v_cmd == 0.0 and controller.w_cmd == 0.0)
        state = world.server._drive_state(RID)
        assert state["v"] == 0.0 and state["w"] == 0.0
        await launch.wait_line(f"robot {RID}", "clustering stopped")
        rest = world.sim.arena.robot_pose(RID)
        t1 = world.sim.t
        await poll(lambda: world.sim.t >= t1 + 2.0, every=0.02)
        still = world.sim.arena.robot_pose(RID)
        assert (still.x, still.y) == pytest.approx((rest.x, rest.y), abs=1e-6)
        assert launch.children[f"robot {RID}"].process.returncode is None
    finally:
        await launch.shutdown()
    assert not any("Traceback" in ln for ln in launch.lines[f"robot {RID}"])
