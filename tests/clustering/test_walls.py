"""Walls in the image and the push of a cube off a wall (thesis chapters 3 and 8)."""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable

import numpy as np
import numpy.typing as npt
import pytest

from clustering import walls
from clustering.behavior import Result
from clustering.cluster import OFF_WALL_M, ClusterPoint, scan_density
from clustering.vision import default_tables
from clustering.walls import Corner, WallStretch, plan_along_wall, wall_behind, wall_feet
from robotics.imagefilter import ImageFilter
from tests.clustering.lockstep import lockstep_sir, rotated, run_pusher
from tests.helpers import RunningWorld
from tests.robotics.conftest import RobotFactory
from viewer.frames import own_to_arena
from world.camera import render
from world.model import Pose, RobotModel, Scenario
from world.sim import Simulation

CAM = RobotModel().camera
TABLES = default_tables()
FILTER = ImageFilter()


def seen_feet(
    cube: tuple[float, float], dist: float, heading_deg: float
) -> npt.NDArray[np.float64]:
    """Wall feet in arena coordinates, seen with camera noise from `dist` before the cube."""
    sim = Simulation(Scenario(cubes=(Pose(cube[0], cube[1], 0.3),)))
    a = math.radians(heading_deg)
    x, y = cube[0] - dist * math.cos(a), cube[1] - dist * math.sin(a)
    image = render(CAM, x, y, a, sim.scene(), sim.noise.camera_sigma, np.random.default_rng(5))
    feet = wall_feet(image, TABLES, FILTER)
    c, s = math.cos(a), math.sin(a)
    return np.stack([x + c * feet[:, 0] - s * feet[:, 1], y + s * feet[:, 0] + c * feet[:, 1]], 1)


@pytest.mark.parametrize("gap", [0.05, 0.09, 0.15])
@pytest.mark.parametrize("off_normal", [-20, 0, 30, 60, 80])
def test_the_wall_behind_a_cube_is_found_where_it_is(gap: float, off_normal: int) -> None:
    """The top wall (y = 2) seen past a cube `gap` off it, from the Pusher's 0.30 m."""
    cube = (1.0, 2.0 - gap)
    feet = seen_feet(cube, 0.30, 90 + off_normal)
    assert len(feet) > 40  # most columns show the wall's foot
    assert float(np.median(np.abs(feet[:, 1] - 2.0))) < 0.015
    wall = wall_behind(feet, cube, walls.ROOM_M)
    assert wall is not None
    assert wall.gap == pytest.approx(gap, abs=0.02)
    assert wall.normal[1] < -0.97  # pointing from the wall down to the cube


def test_no_wall_is_reported_behind_a_cube_in_the_open() -> None:
    assert wall_behind(seen_feet((1.0, 1.4), 0.30, 90), (1.0, 1.4), walls.ROOM_M) is None


@pytest.mark.parametrize("heading_deg", [180, 200, 225, 250])
def test_a_cube_in_a_corner_is_told_from_one_at_a_wall(heading_deg: int) -> None:
    cube = (0.1, 0.1)
    with pytest.raises(Corner):
        wall_behind(seen_feet(cube, 0.30, heading_deg), cube, walls.ROOM_M)


def test_a_push_leg_starts_on_the_wall_side_of_the_cube_away_from_the_target() -> None:
    """Cube 12 cm below the top wall, target down and to the left: the robot starts on the
    cube's right, LANE_M off the wall, so that the line through both centres leaves the
    wall; and it gets there from farther out."""
    wall = WallStretch(0.12, (0.0, -1.0), (1.0, 0.0), (0.0, 2.0))
    cube = (1.0, 1.88)
    plan = plan_along_wall((1.0, 1.58), cube, wall, (0.3, 1.0))
    start = plan.waypoints[-1]
    assert 2.0 - start[1] == pytest.approx(walls.LANE_M)
    assert math.dist(start, cube) == pytest.approx(walls.START_M)
    assert start[0] > cube[0]
    assert plan.waypoints[-2] == pytest.approx((start[0], start[1] - walls.SWING_M))
    assert plan.leg == walls.LEG_M


def test_the_angle_off_the_wall_grows_with_the_room_and_is_bounded() -> None:
    def off_deg(gap: float) -> float:
        wall = WallStretch(gap, (0.0, -1.0), (1.0, 0.0), (0.0, 2.0))
        start = plan_along_wall((1.0, 1.5), (1.0, 2.0 - gap), wall, (0.3, 1.0)).waypoints[-1]
        return math.degrees(math.atan2(start[1] - (2.0 - gap), start[0] - 1.0))

    angles = [off_deg(gap) for gap in (walls.FLUSH_M, 0.11, 0.13, 0.19)]
    assert angles == sorted(angles) and angles[0] > 4.0
    assert angles[-1] == pytest.approx(walls.MAX_OFF_WALL_DEG)


def test_a_cluster_point_along_the_wall_gets_the_cube_pushed_along_it() -> None:
    wall = WallStretch(0.12, (0.0, -1.0), (1.0, 0.0), (0.0, 2.0))
    plan = plan_along_wall((1.0, 1.58), (1.0, 1.88), wall, (0.2, 1.85))
    assert plan.leg is None
    assert plan.waypoints[-1][0] > 1.0


def test_the_route_goes_out_round_a_cube_it_would_otherwise_hit() -> None:
    """The robot beside the cube on the target's side: a straight leg to the start would
    cross the cube, so the route goes out from the wall first; no leg comes near it."""
    wall = WallStretch(0.12, (0.0, -1.0), (1.0, 0.0), (0.0, 2.0))
    cube, robot = (1.0, 1.88), (0.72, 1.80)
    plan = plan_along_wall(robot, cube, wall, (0.5, 1.0))
    assert len(plan.waypoints) == 3
    legs = zip((robot, *plan.waypoints), plan.waypoints, strict=False)
    for a, b in legs:
        assert not walls.in_the_way(a, b, cube)


@pytest.mark.parametrize(
    ("cube", "heading_deg", "ahead"),
    [
        ((1.74, 1.85), -23.6, True),  # 26 cm from the right wall: the leg ends in it
        ((1.0, 1.85), -23.6, False),  # mid-wall: nothing ahead
        ((1.0, 1.91), -3.0, False),  # flush-ish, pushed along the top wall: that wall is no bar
        ((1.5, 1.91), -3.0, False),  # 0.5 m from the corner: beyond the leg
    ],
)
def test_a_wall_ahead_of_a_push_along_the_wall_is_seen(
    cube: tuple[float, float], heading_deg: float, ahead: bool
) -> None:
    """From the start of a leg, 0.20 m behind the cube and facing it, as the Pusher is."""
    feet = seen_feet(cube, walls.START_M, heading_deg)
    a = math.radians(heading_deg)
    assert walls.wall_ahead(feet, cube, (math.cos(a), math.sin(a)), walls.LEG_M) is ahead


def test_a_cube_is_in_the_way_of_a_drive_that_passes_or_ends_near_it() -> None:
    a, b = (0.0, 0.0), (1.0, 0.0)
    assert walls.in_the_way(a, b, (0.5, walls.CLEAR_M - 0.01))
    assert walls.in_the_way(a, b, (1.0 + walls.CLEAR_M - 0.01, 0.0))
    assert not walls.in_the_way(a, b, (0.5, -walls.CLEAR_M - 0.01))
    assert not walls.in_the_way(a, b, (1.0 + walls.CLEAR_M + 0.01, 0.0))
    assert not walls.in_the_way(a, b, (-walls.CLEAR_M - 0.01, 0.0))


async def test_a_pusher_brings_a_cube_off_a_wall_to_its_cluster(
    world_factory: Callable[..., Awaitable[RunningWorld]], robot_factory: RobotFactory
) -> None:
    """End to end in a lockstep world: a cube 9 cm below the top wall, the robot 0.45 m in
    front of it, the cluster point 0.8 m away from the wall and to the side.  The go-round
    of 6.2.3 has no room there; pushed along the wall and off it, the cube arrives."""
    cube = (1.0, 1.91)
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (Pose(*cube, 0.0),), (1.1, 1.47, 100.0)
    )
    await run_pusher(devices, sir, sir_task, (1.1, 1.47, 100.0), (0.5, 1.1))
    ((x, y, _),) = world.sim.truth()["cubes"]
    assert 2.0 - y > walls.ROOM_M
    assert math.hypot(x - 0.5, y - 1.1) < 0.25


async def test_a_pusher_leaves_a_cube_in_the_way_to_the_start_where_it_is(
    world_factory: Callable[..., Awaitable[RunningWorld]], robot_factory: RobotFactory
) -> None:
    """Seed 6 at 37 s, rebuilt: a cube 17 cm below the top wall, the cluster point down to
    the left, so the push off the wall starts on the cube's right, near the corner.  A
    second cube stands 16 cm off the right wall, by the way there.  The robot gives that
    errand up with the second cube in view, and neither cube is pushed."""
    target, blocker = (1.777, 1.828), (1.839, 1.569)
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (Pose(*target, 0.0), Pose(*blocker, 0.0)), (1.5, 1.49, 50.0)
    )
    result = await run_pusher(devices, sir, sir_task, (1.5, 1.49, 50.0), (1.33, 0.88))
    seen = sir.cube
    (tx, ty, _), (bx, by, _) = world.sim.truth()["cubes"]
    assert math.dist((bx, by), blocker) < 0.01
    assert math.dist((tx, ty), target) < 0.01
    assert result is Result.GAVE_UP
    assert seen is not None
    (robot,) = world.sim.truth()["robots"]
    seen_in_arena = own_to_arena(robot["pose"], world.sim.odometry(1), (seen.x, seen.y))
    assert math.dist(seen_in_arena, blocker) < 0.05


async def test_a_push_along_the_wall_stops_short_of_the_next_wall(
    world_factory: Callable[..., Awaitable[RunningWorld]], robot_factory: RobotFactory
) -> None:
    """Seed 6 at 1456 s, rebuilt: a cube 15 cm below the top wall and 26 cm from the right
    wall, the cluster point out from the top wall and a little to the right, so the leg
    along the wall heads for the corner.  The robot leaves the cube short of the right wall."""
    cube = (1.74, 1.85)
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (Pose(*cube, 0.0),), (1.6, 1.45, 70.7)
    )
    result = await run_pusher(devices, sir, sir_task, (1.6, 1.45, 70.7), (1.85, 1.0))
    ((x, y, _),) = world.sim.truth()["cubes"]
    assert result is Result.GAVE_UP
    assert 2.0 - x > 0.2
    assert 2.0 - y > walls.FLUSH_M


def test_a_cluster_point_behind_a_wall_is_moved_inside() -> None:
    """Top wall seen from 0.3 m: a point 0.2 m behind it, and one 0.1 m before it, both end
    OFF_WALL_M below it, where they were along it."""
    feet = seen_feet((1.0, 1.8), 0.30, 90)
    robot = (1.0, 1.5)
    for point in ((1.0, 2.2), (1.1, 1.9)):
        moved = walls.moved_inside(feet, point, robot, 0.35)
        assert moved is not None
        assert moved[0] == pytest.approx(point[0], abs=0.02)
        assert moved[1] == pytest.approx(2.0 - 0.35, abs=0.02)


def test_a_cluster_point_well_inside_or_far_from_the_wall_seen_stays() -> None:
    feet = seen_feet((1.0, 1.8), 0.30, 90)
    assert walls.moved_inside(feet, (1.0, 1.6), (1.0, 1.5), 0.35) is None
    assert walls.moved_inside(feet, (1.0, 1.0), (1.0, 1.5), 0.35) is None
    assert walls.moved_inside(np.empty((0, 2)), (1.0, 2.2), (1.0, 1.5), 0.35) is None


SCATTERED_FEET = [
    (-0.373, 0.163),
    (-0.397, 0.318),
    (-0.383, 0.276),
    (-0.377, 0.274),
    (-0.365, 0.238),
    (-0.354, 0.206),
    (-0.348, 0.204),
    (-0.347, 0.232),
]
"""Wall feet a robot saw 0.5 m off in a recorded run (`implicit` seed 6, 1533 s, robot 6's
frame), with the feet of two farther stretches that play no part."""


def test_a_line_fitted_through_the_robot_does_not_move_the_cluster_point() -> None:
    """The line through these scattered feet passes 6 cm from the robot, on the far side
    from the cluster point; taken for a wall, it moved the point 0.65 m, out of the arena."""
    farther = [(0.6 + 0.008 * i, 0.275 - 0.012 * i) for i in range(11)]
    farther += [(-0.142 + 0.008 * i, 0.553 - 0.006 * i) for i in range(8)]
    feet = np.array(SCATTERED_FEET + farther)
    robot = (-0.295, -0.293)
    stretch = walls.wall_behind(feet, (0.0, 0.0), walls.NEAR_M)
    assert stretch is not None and abs(stretch.gap_of(*robot)) < walls.ROBOT_CLEAR_M
    assert walls.moved_inside(feet, (0.0, 0.0), robot, 0.35) is None


def test_a_cluster_point_in_a_corner_is_not_moved_along_a_guess() -> None:
    feet = seen_feet((0.1, 0.1), 0.30, 225)
    assert walls.moved_inside(feet, (0.05, 0.05), (0.31, 0.31), 0.35) is None


async def test_a_robot_moves_its_drifted_cluster_point_out_of_the_wall_it_sees(
    world_factory: Callable[..., Awaitable[RunningWorld]], robot_factory: RobotFactory
) -> None:
    """Lockstep: the robot faces the top wall from 0.45 m with its cluster point 0.3 m
    behind it (as dead reckoning left one in a recorded run).  A density scan sees the wall,
    and the cluster point ends OFF_WALL_M inside it, in the arena."""
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (), (1.0, 1.55, 90.0)
    )
    try:
        cluster = ClusterPoint()
        here = sir.pose  # the own frame is turned against the arena's by `turn`
        turn = math.radians(here.theta_deg - 90.0)
        behind = (0.0, 0.75)  # (1.0, 2.3) in the arena, 0.3 m behind the wall
        await cluster.adopt(
            devices, sir, *rotated(behind, turn, (here.x, here.y)), 1.0, founded_at=0.0
        )
        scan = await scan_density(devices, sir)
        await cluster.keep_off_walls(devices, sir, scan.walls)
        pose = sir.pose
    finally:
        sir_task.cancel()
    truth = world.sim.arena.robot_pose(1)
    # The cluster point is the own frame's origin, `pose` away from the robot.
    back = math.radians(pose.theta_deg) - truth.theta
    cx, cy = rotated((-pose.x, -pose.y), -back, (truth.x, truth.y))
    assert cx == pytest.approx(1.0, abs=0.03)
    assert 2.0 - cy == pytest.approx(OFF_WALL_M, abs=0.03)
    assert cluster.known and cluster.density == 1.0
