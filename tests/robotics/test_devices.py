"""Drive, Camera and PSDs of an in-process robot against an in-process lockstep world.

The world has no cubes and no noise, so ground truth (read by the test, never by the
robot) must match what the devices were asked to do.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from robotics.timer import RESOLUTION_S
from tests.helpers import Watch
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import EMPTY, angle_diff, body, onto_the_grid
from world.sim import ALIVE

RADIUS = 0.06


async def test_registered_robot_appears_in_truth_and_status(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY)
    c = world.client()
    truth = Watch(c, world.keys.truth)
    d = await robot_factory(world, 7, (0.4, 0.7, math.radians(30)))
    assert d.link.registered.is_set() and d.link.instance == world.server.instance
    # The robot learns how far one lockstep round may move the clock (robotics/timer.py).
    assert d.link.max_skip == world.server.config.max_skip
    assert d.link.mode == "lockstep"
    msg = await truth.wait_for(lambda m: body(m, 7) is not None)
    b = body(msg, 7)
    assert b is not None and b["status"] == ALIVE
    assert b["pose"] == pytest.approx([0.4, 0.7, math.radians(30)], abs=1e-6)
    status = await world.admin(c, "status")
    assert {"id": 7, "status": ALIVE, "token": True} in status["robots"]


async def test_straight_moves_the_body_as_asked(world_factory, robot_factory: RobotFactory) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 1, (0.5, 1.0, 0.0))
    started = await d.drive.straight(0.3, 0.2)
    assert not started.done and started.remaining == pytest.approx(0.3)
    assert not await d.drive.done()
    # Part-way, the remaining distance shrinks and the segment is not done yet.
    await d.timer.sleep(0.5)
    midway = await d.drive.state()
    assert not midway.done and 0.0 < midway.remaining < 0.3
    end = await d.drive.wait()
    assert end.done and not end.stalled
    assert await d.drive.remaining() == pytest.approx(0.0, abs=1e-6)
    pose = world.sim.arena.robot_pose(1)
    assert math.hypot(pose.x - 0.8, pose.y - 1.0) < 0.01, pose
    assert abs(pose.theta) < math.radians(0.5)
    x, y, th = await d.drive.position()
    assert (x, y) == pytest.approx((0.3, 0.0), abs=0.01) and th == pytest.approx(0.0, abs=0.5)


async def test_turn_is_in_degrees(world_factory, robot_factory: RobotFactory) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 2, (1.0, 1.0, 0.0))
    await d.drive.turn(90.0, 90.0)
    end = await d.drive.wait()
    assert end.done and end.theta_deg == pytest.approx(90.0, abs=1.0)
    pose = world.sim.arena.robot_pose(2)
    assert math.degrees(angle_diff(pose.theta, math.pi / 2)) == pytest.approx(0.0, abs=1.0)
    assert math.hypot(pose.x - 1.0, pose.y - 1.0) < 0.005, "a turn on the spot"
    await d.drive.turn(-45.0, 180.0)
    end = await d.drive.wait()
    assert end.theta_deg == pytest.approx(45.0, abs=1.0)
    assert math.degrees(world.sim.arena.robot_pose(2).theta) == pytest.approx(45.0, abs=1.0)
    assert (await d.drive.compass()) == pytest.approx(45.0, abs=1.0)


async def test_set_speed_drives_until_told_otherwise(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 3, (0.5, 1.0, 0.0))
    await onto_the_grid(d.timer)
    await d.drive.set_speed(0.1, 0.0)
    t0 = d.timer.now()
    await d.timer.sleep(2.0)
    assert d.timer.now() - t0 == pytest.approx(2.0, abs=0.011)
    st = await d.drive.state()
    assert not st.done, "a speed command has no end"
    moved = world.sim.arena.robot_pose(3).x - 0.5
    assert moved == pytest.approx(0.2, abs=0.01)  # 2 s at 0.1 m/s, less the short ramp
    assert world.sim.record(3).controller.v_cmd == pytest.approx(0.1)
    # A turn rate in degrees per second.
    await d.drive.set_speed(0.0, 45.0)
    th0 = world.sim.arena.robot_pose(3).theta
    await d.timer.sleep(2.0)
    turned = math.degrees(angle_diff(world.sim.arena.robot_pose(3).theta, th0))
    assert turned == pytest.approx(90.0, abs=3.0)
    await d.drive.stop()
    stopped = await d.drive.wait(5.0)
    assert stopped.done
    c = world.sim.record(3).controller
    assert c.v_cmd == 0.0 and c.w_cmd == 0.0
    still = world.sim.arena.robot_pose(3)
    await d.timer.sleep(1.0)
    assert world.sim.arena.robot_pose(3) == pytest.approx(still)


async def test_set_position_rebases_odometry(world_factory, robot_factory: RobotFactory) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 4, (0.5, 0.5, 0.0))
    await d.drive.straight(0.1, 0.2)
    await d.drive.wait()
    assert (await d.drive.position())[:2] == pytest.approx((0.1, 0.0), abs=0.005)
    st = await d.drive.set_position(1.0, 2.0, 90.0)
    assert (st.x, st.y, st.theta_deg) == pytest.approx((1.0, 2.0, 90.0), abs=1e-6)
    assert await d.drive.position() == pytest.approx((1.0, 2.0, 90.0), abs=1e-6)
    # Driving on: the own frame moves along its own heading (+y), the body along +x in truth.
    await d.drive.straight(0.2, 0.2)
    await d.drive.wait()
    x, y, th = await d.drive.position()
    assert (x, y, th) == pytest.approx((1.0, 2.2, 90.0), abs=0.01)
    pose = world.sim.arena.robot_pose(4)
    assert (pose.x, pose.y) == pytest.approx((0.8, 0.5), abs=0.01)


async def test_camera_frame_shape_and_time(world_factory, robot_factory: RobotFactory) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 5, (1.0, 1.0, 0.0))
    await d.timer.sleep(0.37)
    frame = await d.camera.frame()
    assert frame.image.shape == (60, 80, 3) and frame.image.dtype == np.uint8
    assert frame.t == pytest.approx(d.timer.now(), abs=d.timer.dt)
    assert frame.t >= 0.37 - 1e-9
    assert int(frame.image.max()) > int(frame.image.min()), "the frame shows something"
    # Frames follow simulated time.
    await d.timer.sleep(0.5)
    later = await d.camera.frame()
    assert later.t - frame.t == pytest.approx(0.5, abs=RESOLUTION_S + d.timer.dt)


async def test_front_psd_decreases_towards_a_wall(
    world_factory, robot_factory: RobotFactory
) -> None:
    world = await world_factory(EMPTY)
    d = await robot_factory(world, 6, (1.2, 1.0, 0.0))  # facing the wall at x = 2
    first = await d.psds.read()
    assert first.front == pytest.approx(2.0 - 1.2 - RADIUS, abs=0.005)
    await d.drive.set_speed(0.15, 0.0)
    readings = [first.front]
    while readings[-1] > 0.15:
        await d.timer.sleep(0.2)
        r = await d.psds.read()
        assert r.t == pytest.approx(d.timer.now(), abs=d.timer.dt)
        truth_x = world.sim.arena.robot_pose(6).x
        assert r.front == pytest.approx(2.0 - truth_x - RADIUS, abs=0.005)
        readings.append(r.front)
        assert len(readings) < 60, f"never got near the wall: {readings}"
    await d.drive.stop()
    assert all(b < a for a, b in itertools.pairwise(readings)), readings
    assert readings[0] - readings[-1] > 0.4
