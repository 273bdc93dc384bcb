"""No body spawns overlapping another: a requested pose on top of a body or a wall is
refused, and a scenario start or random pose that would overlap gives way to a free one."""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable

import pytest

from tests.helpers import ReplyError, RobotClient, RunningWorld
from world.model import NoiseModel, Pose, Scenario, Wall
from world.sim import Simulation

WorldFactory = Callable[..., Awaitable[RunningWorld]]
SCENE = Scenario(
    cubes=(Pose(0.5, 0.5, 0.0),),
    walls=(Wall(1.0, 0.2, 1.0, 1.8),),
    noise=NoiseModel.off(),
)


def overlaps_anything(sim: Simulation, rid: int) -> bool:
    """Another robot, a cube or a wall inside robot `rid`'s disc (checked with plain geometry)."""
    p, r = sim.arena.robot_pose(rid), sim.model.radius_m
    for other in sim.robots:
        q = sim.arena.robot_pose(other)
        if other != rid and math.hypot(p.x - q.x, p.y - q.y) < 2 * r - 1e-6:
            return True
    half = sim.scenario.cube_size / 2
    for c in sim.arena.cube_poses():
        dx, dy = abs(p.x - c.x), abs(p.y - c.y)  # the test's cubes are not rotated
        if math.hypot(max(dx - half, 0), max(dy - half, 0)) < r - 1e-6:
            return True
    for w in sim.scenario.walls:  # vertical walls only in these tests
        lo, hi = sorted((w.y1, w.y2))
        d = math.hypot(p.x - w.x1, max(lo - p.y, 0, p.y - hi))
        if d < r + w.thickness / 2 - 1e-6:
            return True
    return min(p.x, p.y, sim.scenario.width - p.x, sim.scenario.height - p.y) < r - 1e-6


async def test_a_requested_pose_on_another_body_or_a_wall_is_refused(
    world_factory: WorldFactory,
) -> None:
    world = await world_factory(SCENE)
    c = world.client()
    async with RobotClient(c, world.keys, 1) as first:
        await first.register(pose=[1.5, 1.5, 0.0])
        for rid, pose, what in [
            (2, [1.55, 1.52, 0.0], "robot 1"),
            (3, [0.53, 0.5, 0.0], "cube 0"),
            (4, [1.02, 1.0, 0.0], "a wall"),
            (5, [0.03, 1.0, 0.0], "a wall"),  # the arena border
        ]:
            async with RobotClient(c, world.keys, rid) as late:
                with pytest.raises(ReplyError) as err:
                    await late.register(pose=pose)
                assert err.value.error == "PayloadError"
                assert f"overlaps {what}" in err.value.message, err.value.message
                assert rid not in world.sim.robots
        async with RobotClient(c, world.keys, 6) as beside:  # touching distance is fine
            await beside.register(pose=[1.5 + 2 * world.sim.model.radius_m + 1e-3, 1.5, 0.0])
        assert world.sim.arena.robot_pose(1).as_list() == pytest.approx([1.5, 1.5, 0.0])


def test_random_poses_avoid_inner_walls() -> None:
    walls = tuple(Wall(x, 0.05, x, 1.95, 0.02) for x in (0.3, 0.6, 0.9, 1.2, 1.5, 1.8))
    sim = Simulation(Scenario(walls=walls, noise=NoiseModel.off(), seed=4))
    for rid in range(1, 31):
        sim.spawn(rid)
    assert [rid for rid in sim.robots if overlaps_anything(sim, rid)] == []


def test_a_taken_scenario_start_gives_way_to_a_free_pose() -> None:
    scen = Scenario(robot_starts={1: Pose(1.0, 1.0, 0.0)}, noise=NoiseModel.off())
    sim = Simulation(scen)
    sim.spawn(7, Pose(1.02, 1.0, 0.0))  # a body pushed onto robot 1's start meanwhile
    sim.spawn(1)
    assert sim.arena.robot_pose(1).as_list() != [1.0, 1.0, 0.0]
    assert not overlaps_anything(sim, 1)
    free = Simulation(scen)
    free.spawn(1)
    assert free.arena.robot_pose(1).as_list() == [1.0, 1.0, 0.0], "a free start is kept"
