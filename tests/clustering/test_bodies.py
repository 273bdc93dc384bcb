"""Other robots in the camera image (thesis chapter 3): a Pusher leaving a cube near a wall
to the robot already at it, and a Communicator turning to the robot it sees."""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable

import numpy as np
import pytest

from clustering.behavior import Result, Status
from clustering.bodies import robots_seen
from clustering.cluster import ClusterPoint
from clustering.communicator import Communicator, robot_ahead
from clustering.hello import HelloInbox, Rule
from clustering.vision import default_tables
from robotics.imagefilter import ImageFilter
from tests.clustering.lockstep import lockstep_sir, run_pusher
from tests.helpers import RunningWorld
from tests.robotics.conftest import RobotFactory
from world.model import Pose, Scenario
from world.sim import Simulation

TABLES = default_tables()
FILTER = ImageFilter()


def seen_by_robot_1(sim: Simulation, seed: int = 3) -> np.ndarray:
    """Robot 1's camera frame, with the scenario's camera noise, through `robots_seen`."""
    sim.record(1).rng = np.random.default_rng(seed)
    return robots_seen(sim.camera_frame(1), TABLES, FILTER)


@pytest.mark.parametrize("ahead", [0.22, 0.3, 0.45, 0.7, 1.0])
@pytest.mark.parametrize("aside", [-0.1, 0.0, 0.12])
def test_a_robot_in_view_is_placed_where_it_stands(ahead: float, aside: float) -> None:
    sim = Simulation(Scenario(cubes=(Pose(0.3, 1.7, 0.0),)))
    sim.spawn(1, Pose(0.4, 1.0, 0.0))
    sim.spawn(2, Pose(0.4 + ahead, 1.0 + aside, 1.0))
    ((forward, left),) = seen_by_robot_1(sim)
    assert math.hypot(forward - ahead, left - aside) < 0.03


def test_two_robots_apart_in_view_are_two() -> None:
    sim = Simulation(Scenario())
    sim.spawn(1, Pose(0.4, 1.0, 0.0))
    sim.spawn(2, Pose(0.9, 1.2, 0.0))
    sim.spawn(3, Pose(1.0, 0.8, 0.0))
    seen = sorted(map(tuple, seen_by_robot_1(sim).round(2)))
    assert len(seen) == 2
    assert math.dist(seen[0], (0.5, 0.2)) < 0.04
    assert math.dist(seen[1], (0.6, -0.2)) < 0.04


def test_a_robot_touching_is_seen_no_nearer_than_the_bottom_row() -> None:
    sim = Simulation(Scenario())
    sim.spawn(1, Pose(0.4, 1.0, 0.0))
    sim.spawn(2, Pose(0.53, 1.0, 0.0))
    ((forward, left),) = seen_by_robot_1(sim)
    assert 0.13 <= forward < 0.2
    assert abs(left) < 0.01


@pytest.mark.parametrize(("heading", "seed"), [(0.0, 1), (0.3, 2), (-0.3, 3), (math.pi, 4)])
def test_cubes_and_walls_are_not_taken_for_robots(heading: float, seed: int) -> None:
    cubes = tuple(Pose(0.9 + 0.1 * i, 1.0 + 0.08 * (i % 3 - 1), 0.3 * i) for i in range(6))
    sim = Simulation(Scenario(cubes=cubes))
    sim.spawn(1, Pose(0.4, 1.0, heading))
    assert len(seen_by_robot_1(sim, seed)) == 0


@pytest.mark.parametrize("other", [(1.13, 1.88), None])
async def test_a_pusher_leaves_a_cube_by_a_wall_to_the_robot_at_it(
    world_factory: Callable[..., Awaitable[RunningWorld]],
    robot_factory: RobotFactory,
    other: tuple[float, float] | None,
) -> None:
    """A cube 16 cm below the top wall, with room for no go-round: with another robot
    standing by it, the Pusher leaves it alone; with none, it pushes it off the wall."""
    cube = (1.0, 1.84)
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory,
        robot_factory,
        (Pose(*cube, 0.0),),
        (1.0, 1.4, 90.0),
        () if other is None else (other,),
    )
    result = await run_pusher(devices, sir, sir_task, (1.0, 1.4, 90.0), (0.4, 1.0))
    ((x, y, _),) = world.sim.truth()["cubes"]
    if other is not None:
        assert result is Result.GAVE_UP
        assert math.dist((x, y), cube) < 0.01
    else:
        assert math.dist((x, y), cube) > 0.2


async def test_a_communicator_turns_to_the_robot_the_camera_sees_aside(
    world_factory: Callable[..., Awaitable[RunningWorld]], robot_factory: RobotFactory
) -> None:
    """Robot 2 stands 0.2 m off, 25 degrees to the left, where the front PSD misses it:
    the Communicator turns to the body in view and measures the range to it."""
    ahead = 0.2
    other = (0.6 + ahead * math.cos(math.radians(25)), 1.0 + ahead * math.sin(math.radians(25)))
    _, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (), (0.6, 1.0, 0.0), others=(other,)
    )
    try:
        talk = Communicator(
            devices, sir, ClusterPoint(), Status(1, "local"), HelloInbox(devices.radio), Rule.DENSER
        )
        assert sir.psd is not None and sir.psd.front > 0.5  # the front PSD misses it
        range_m, seen = await talk._face_body(await talk._robots_in_view(), 0.92)
        assert abs(range_m - ahead) < 0.02
        assert robot_ahead(seen, range_m)
    finally:
        sir_task.cancel()


def robot_2_at(truth: dict[str, object]) -> tuple[float, float]:
    (robot,) = [r for r in truth["robots"] if r["id"] == 2]  # type: ignore[attr-defined]
    return robot["pose"][0], robot["pose"][1]


@pytest.mark.parametrize(("other", "in_the_way"), [((1.2, 1.0), True), ((1.2, 1.3), False)])
async def test_a_pusher_stops_for_a_robot_in_the_way_of_its_push(
    world_factory: Callable[..., Awaitable[RunningWorld]],
    robot_factory: RobotFactory,
    other: tuple[float, float],
    in_the_way: bool,
) -> None:
    """Robot 2 stands still on the line from the cube to the cluster point (thesis 5.3: a
    Pusher that meets robots on its way tries to avoid them).  The Pusher stops short of
    it and, as it does not move off, leaves the cube; a robot well beside the path is
    passed, and the cube is delivered."""
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (Pose(0.8, 1.0, 0.0),), (0.5, 1.0, 0.0), (other,)
    )
    result = await run_pusher(devices, sir, sir_task, (0.5, 1.0, 0.0), (1.7, 1.0))
    truth = world.sim.truth()
    ((x, _, _),) = truth["cubes"]
    assert math.dist(robot_2_at(truth), other) < 0.005
    if in_the_way:
        assert result is Result.OBSTACLE
        assert x < other[0] - 0.06 - 0.025
    else:
        assert result is Result.DONE
        assert x > 1.5
