"""Unit tests of the clustering pieces of thesis 6.1-6.2: cycle rule, 60 degree rule, frames."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from clustering import motion
from clustering.behavior import Behavior, Result, Status
from clustering.cluster import OWN_READINGS, ClusterPoint, angle_at_cube_deg
from clustering.commander import Commander
from clustering.explorer import TURN_STEP_DEG, Avoider, Explorer, crossing_cycle
from clustering.implicit import transition
from clustering.local import FirstClusterPoint
from clustering.pusher import Pusher
from clustering.sir import BACKING_CLEAR_M, MEMORY_S, SIR, CubeEstimate, Pose2
from clustering.vision import default_tables
from robotics.drive import DriveState
from tests.clustering.lockstep import cluster_at, lockstep_sir, run_pusher
from tests.helpers import RunningWorld
from world.model import NoiseModel, Pose, Scenario


@pytest.mark.parametrize(
    "events, allowed",
    [
        (("c", "o", "c"), True),
        (("c", "s", "o", "c"), True),
        (("c", "o", "s", "c"), True),
        (("c", "s", "o", "s", "c"), True),
        (("s", "c", "o", "c"), True),
        (("c", "c"), False),
        (("c", "o", "o", "c"), False),
        (("o", "c", "o"), False),  # not traced, as in the thesis (one redundant turn)
        (("c", "s", "s", "c"), False),
    ],
)
def test_explorer_cycle_rule(events: tuple[str, ...], allowed: bool) -> None:
    assert crossing_cycle(events) is allowed


def test_sixty_degree_rule_geometry() -> None:
    robot = Pose2(0.0, 0.0, 0.0)
    # Robot, cube and cluster point in a line: 0 degrees, push straight away.
    assert angle_at_cube_deg(robot, (1.0, 0.0), (2.0, 0.0)) == pytest.approx(0.0, abs=1e-9)
    # Cluster point behind the robot: 180 degrees, drive round the cube.
    assert angle_at_cube_deg(robot, (1.0, 0.0), (-1.0, 0.0)) == pytest.approx(180.0)
    # A right angle at the cube.
    assert angle_at_cube_deg(robot, (1.0, 0.0), (1.0, 1.0)) == pytest.approx(90.0)
    assert angle_at_cube_deg(robot, (1.0, 0.0), (2.0, 1.0)) < 60.0
    assert angle_at_cube_deg(robot, (1.0, 0.0), (1.2, 1.0)) > 60.0


def test_pose_transforms_round_trip() -> None:
    rng = np.random.default_rng(7)
    for _ in range(100):
        pose = Pose2(*rng.uniform(-2, 2, 2), float(rng.uniform(-180, 180)))
        gx, gy = rng.uniform(-2, 2, 2)
        fx, ly = pose.to_local(gx, gy)
        assert pose.to_global(fx, ly) == pytest.approx((gx, gy), abs=1e-9)
        assert math.hypot(fx, ly) == pytest.approx(pose.distance(gx, gy))
    ahead = Pose2(1.0, 1.0, 90.0)
    assert ahead.bearing_deg(1.0, 2.0) == pytest.approx(0.0, abs=1e-9)
    assert ahead.bearing_deg(0.0, 1.0) == pytest.approx(90.0)


def test_behaviour_priority_is_avoid_push_explore() -> None:
    for current in ("explore", "push", "avoid"):
        for result in (Result.STALLED, Result.OBSTACLE, Result.ROBOT_FOUND):
            assert transition(current, result) == "avoid"
    assert transition("explore", Result.CUBE_FOUND) == "push"
    for result in (Result.DONE, Result.CUBE_LOST, Result.GAVE_UP, Result.NEW_CLUSTER):
        assert transition("push", result) == "explore"
    assert transition("avoid", Result.DONE) == "explore"


class _Scripted(Behavior):
    def __init__(self, name: str, results: list[Result], log: list[str]) -> None:
        self.name, self.results, self.log = name, results, log

    async def run(self) -> Result:
        self.log.append(self.name)
        if not self.results:
            raise _Finished
        return self.results.pop(0)


class _Finished(Exception):
    pass


class _Drive:
    async def stop(self) -> None:
        self.stopped = True


class _Timer:
    def now(self) -> float:
        return 0.0


class _Devices:
    robot_id = 1

    def __init__(self) -> None:
        self.drive = _Drive()
        self.timer = _Timer()


async def test_commander_runs_one_behaviour_at_a_time_by_result_code() -> None:
    log: list[str] = []
    behaviours = {
        "explore": _Scripted("explore", [Result.CUBE_FOUND, Result.STALLED], log),
        "push": _Scripted("push", [Result.DONE], log),
        "avoid": _Scripted("avoid", [], log),
    }
    devices = _Devices()
    commander = Commander(devices, Status(1, "t"), behaviours, "explore", transition)  # type: ignore[arg-type]
    with pytest.raises(_Finished):
        await commander.run()
    assert log == ["explore", "push", "explore", "avoid"]
    assert devices.drive.stopped  # the motors stop whenever the Commander ends


async def test_adopting_a_cluster_point_rebases_the_frame(world_factory, robot_factory) -> None:  # type: ignore[no-untyped-def]
    scenario = Scenario(width=2.0, height=2.0, noise=NoiseModel.off(), cubes=(Pose(1.5, 1.5, 0.0),))
    world: RunningWorld = await world_factory(scenario)
    devices = await robot_factory(world, 3, pose=(0.5, 0.6, 0.3))
    sir = SIR(devices, default_tables())
    await sir.poll()
    cluster = ClusterPoint()
    # The true point (1.2, 1.0) in the arena, expressed in the robot's current own frame.
    start = sir.pose
    true_here = (0.5, 0.6, 0.3)
    dx, dy = 1.2 - true_here[0], 1.0 - true_here[1]
    c, s = (
        math.cos(true_here[2] - math.radians(start.theta_deg)),
        math.sin(true_here[2] - math.radians(start.theta_deg)),
    )
    local = (c * dx + s * dy, -s * dx + c * dy)  # arena offset turned into the own frame
    gx, gy = start.x + local[0], start.y + local[1]
    cluster.remeasured(0.9)
    await cluster.adopt(devices, sir, gx, gy, 0.5, founded_at=devices.timer.now())
    assert cluster.known and cluster.density == 0.5
    cluster.remeasured(0.7)
    assert cluster.density == pytest.approx(0.6)  # readings of the old point are gone
    pose = sir.pose
    # The cluster point is now the origin, and it is where the point really is.
    assert pose.distance(0.0, 0.0) == pytest.approx(math.hypot(dx, dy), abs=1e-6)
    assert math.hypot(pose.x + local[0], pose.y + local[1]) == pytest.approx(0.0, abs=1e-6)
    await cluster.shift(devices, sir, 0.2, 0.0)
    assert sir.pose.x == pytest.approx(pose.x - 0.1, abs=1e-6)  # half-way to the centre of density


@pytest.mark.parametrize("cluster_type, adopts", [(ClusterPoint, True), (FirstClusterPoint, False)])
async def test_a_denser_spot_replaces_the_point_in_case_0_but_not_under_the_age_rule(  # type: ignore[no-untyped-def]
    world_factory, robot_factory, cluster_type: type[ClusterPoint], adopts: bool
) -> None:
    """6.2.3 step 3: a Pusher that measures nine cubes where its point held one takes the
    spot (case 0, `local`); under the age rule it keeps its first point and pushes."""
    group = tuple(Pose(1.2 + 0.06 * i, 1.0 + 0.06 * j, 0.0) for i in range(3) for j in (-1, 0, 1))
    start = (0.6, 1.0, 0.0)
    _, devices, sir, sir_task = await lockstep_sir(world_factory, robot_factory, group, start)
    result = await run_pusher(devices, sir, sir_task, start, (0.5, 0.4), cluster_type, 1e-3)
    assert (result is Result.NEW_CLUSTER) is adopts


@pytest.mark.parametrize("blocked_behind", [False, True])
async def test_a_density_read_off_the_fixed_distance_adopts_nothing(  # type: ignore[no-untyped-def]
    world_factory, robot_factory, blocked_behind: bool
) -> None:
    """6.2.2: the density is read from one fixed distance, as it depends strongly on it.  A
    robot 0.2 m from nine cubes backs off to 0.3 m and takes the spot; one that cannot back
    off (a cube it saw is right behind it) reads the spot denser, and takes nothing."""
    group = tuple(Pose(1.2 + 0.06 * i, 1.0 + 0.06 * j, 0.0) for i in range(3) for j in (-1, 0, 1))
    start = (1.0, 1.0, 0.0)
    _, devices, sir, sir_task = await lockstep_sir(world_factory, robot_factory, group, start)
    try:
        cluster = await cluster_at(devices, sir, start, (0.5, 0.4), ClusterPoint, 1e-3)
        if blocked_behind:
            x, y = sir.pose.to_global(-0.1, 0.0)
            sir.seen.append(CubeEstimate(x, y, devices.timer.now(), 0.1, 0))
        assert await sir.look() is not None
        pusher = Pusher(devices, sir, cluster, Status(1, "implicit"), np.random.default_rng(1))
        result = await pusher.run()
    finally:
        sir_task.cancel()
    assert (result is Result.NEW_CLUSTER) is not blocked_behind


def test_the_own_density_is_the_mean_of_its_latest_readings() -> None:
    """One reading of the own cluster from a lucky spot must not keep every other cluster
    out (seed 1 on 91e0ac3: a reading of 1.93 where others read 0.45 to 0.70)."""
    cluster = ClusterPoint(known=True, density=0.6)
    cluster.readings.append(0.6)
    cluster.remeasured(1.8)
    assert cluster.density == pytest.approx(1.2)
    for _ in range(OWN_READINGS):
        cluster.remeasured(0.5)
    assert cluster.density == pytest.approx(0.5)  # the outlier is forgotten


async def test_a_cube_looked_for_again_is_not_taken_for_another_far_off(  # type: ignore[no-untyped-def]
    world_factory, robot_factory
) -> None:
    """A Pusher that lost its cube looks for it where it was, not for any cube in view
    (a recorded run drove a metre to another one and into a wall)."""
    scenario = Scenario(width=2.0, height=2.0, noise=NoiseModel.off(), cubes=(Pose(1.6, 1.0, 0.0),))
    world: RunningWorld = await world_factory(scenario)
    devices = await robot_factory(world, 2, pose=(0.6, 1.0, 0.0))
    sir = SIR(devices, default_tables())
    await sir.poll()
    pusher = Pusher(devices, sir, ClusterPoint(), Status(2, "implicit"), np.random.default_rng(1))
    ahead = sir.pose.to_global(0.3, 0.0)
    assert await pusher._relocate(ahead) is None  # the only cube is 0.7 m beyond
    assert abs(sir.pose.theta_deg) < 1.0  # turned back to where it looked first
    seen = await pusher._relocate(sir.pose.to_global(1.0, 0.0))
    assert seen is not None and seen.distance == pytest.approx(1.0, abs=0.05)


async def test_an_explorer_turning_away_from_a_robot_answers_its_call(
    world_factory, robot_factory
) -> None:  # type: ignore[no-untyped-def]
    """A robot that met another turns away from it step by step; the other's call comes
    while it turns, so the Explorer asks after each step (strategies local and age), not
    only once it has turned and the caller is out of its PSDs' view."""
    _, devices, sir, sir_task = await lockstep_sir(
        world_factory,
        robot_factory,
        (),
        (1.0, 1.87, 90.0),  # 7 cm below the top wall
    )
    headings: list[float] = []

    async def called(d: object, s: SIR) -> bool:
        headings.append(s.pose.theta_deg)
        return len(headings) == 2  # the call comes after the first check

    try:
        explorer = Explorer(
            devices,
            sir,
            ClusterPoint(),
            Status(1, "local"),
            np.random.default_rng(1),
            called=called,
        )
        assert await explorer.run() is Result.ROBOT_FOUND
        turned = abs((headings[1] - headings[0] + 180.0) % 360.0 - 180.0)
        assert len(headings) == 2 and abs(turned - TURN_STEP_DEG) < 5.0  # one step in
    finally:
        sir_task.cancel()


async def test_an_avoider_does_not_back_into_a_cube_it_saw(world_factory, robot_factory) -> None:  # type: ignore[no-untyped-def]
    """No PSD looks back (thesis 2.1): a robot backing up used to push cubes behind it into
    walls, where none can be brought back (recorded `age` seed 6, 828 s).  A robot that saw
    a cube, then turned its back on it, backs up only as far as it clears the cube."""
    cube = Pose(1.66, 1.0, 0.0)
    world, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (cube,), (1.5, 1.0, 0.0)
    )
    try:
        assert await sir.look() is not None
        await motion.turn(devices, sir, 180.0)  # the cube is now 16 cm behind the centre
        await Avoider(devices, sir, np.random.default_rng(1)).run()
    finally:
        sir_task.cancel()
    x, y, _ = world.sim.truth()["cubes"][0]
    assert math.dist((x, y), (cube.x, cube.y)) < 0.005, "the cube was pushed"


def test_room_behind_counts_recent_cubes_behind_and_forgets_on_a_rebase() -> None:
    now = SimpleNamespace(t=100.0)
    devices = SimpleNamespace(timer=SimpleNamespace(now=lambda: now.t))
    sir = SIR(devices, default_tables())  # type: ignore[arg-type]
    sir.drive = DriveState(
        t=100.0, done=True, remaining=0.0, stalled=False, x=0.0, y=0.0, theta_deg=0.0
    )
    assert sir.room_behind(0.2) == 0.2
    sir.seen.append(CubeEstimate(-0.2, 0.0, 95.0, 0.2, 1))  # straight behind
    assert sir.room_behind(0.2) == pytest.approx(0.2 - BACKING_CLEAR_M)
    sir.seen.append(CubeEstimate(-0.12, 0.09, 95.0, 0.2, 2))  # behind, off to the left
    assert sir.room_behind(0.2) == pytest.approx(0.12 - math.sqrt(BACKING_CLEAR_M**2 - 0.09**2))
    sir.seen.append(CubeEstimate(-0.01, 0.09, 95.0, 0.2, 3))  # beside, touching
    assert sir.room_behind(0.2) == 0.0
    now.t = 95.0 + MEMORY_S + 0.1  # all seen too long ago
    assert sir.room_behind(0.2) == 0.2
    now.t = 100.0
    sir.seen.append(CubeEstimate(0.2, 0.0, 99.0, 0.2, 4))  # in front: no matter
    sir.seen.append(CubeEstimate(-0.1, 0.2, 99.0, 0.2, 5))  # behind, but clear to the side
    assert sir.room_behind(0.2) == 0.0
    sir.rebased()
    assert sir.room_behind(0.2) == 0.2


def test_the_trail_of_a_pushed_cube_is_one_cube_not_many() -> None:
    """A Pusher sights its cube every 0.3 s as it pushes it along: after delivering it,
    the robot must still be free to back up over the cube's old places."""
    devices = SimpleNamespace(timer=SimpleNamespace(now=lambda: 10.0))
    sir = SIR(devices, default_tables())  # type: ignore[arg-type]
    sir.drive = DriveState(
        t=10.0, done=True, remaining=0.0, stalled=False, x=0.5, y=0.0, theta_deg=0.0
    )
    for i in range(15):  # pushed from x = 0 to x = 0.5 + contact, 3.6 cm per sighting
        sir._remember(CubeEstimate(0.09 + 0.036 * i, 0.0, 5.0 + 0.3 * i, 0.09, i))
    sir._remember(CubeEstimate(0.5, 0.5, 9.0, 0.5, 99))  # another cube, well apart
    assert [(round(c.x, 3), c.y) for c in sir.seen] == [(0.594, 0.0), (0.5, 0.5)]
    assert sir.room_behind(0.2) == 0.2
