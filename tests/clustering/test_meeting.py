"""Two robot processes meet head-on and end with one cluster point (strategy `local`, 6.2.4).

Each process (tests/clustering/meeting_robot.py) runs the real runtime, Explorer and
Communicator, and starts with a cluster point of its own at the origin of a frame of its
own, rotated and shifted arbitrarily.  The world is the real server, lockstep and with its
sensor noise on; the test reads the ground truth, which the robots never see.  After the
meeting, the origin of the loser's re-based frame must lie within 0.10 m of the winner's
(framesync's tolerance), and the winner must have kept its frame.
"""

from __future__ import annotations

import json
import math

import pytest

from tests.helpers import RunningWorld
from tests.robotics.support import RecordingLauncher, poll
from world.model import NoiseModel, Pose, Scenario
from world.sim import ALIVE

TOLERANCE_M = 0.10
ARENA = Scenario(
    width=2.0,
    height=2.0,
    noise=NoiseModel(),
    seed=5,
    robot_starts={1: Pose(0.55, 1.0, 0.0), 2: Pose(1.45, 1.02, math.pi)},
)
ROBOTS = {
    1: ["--frame=0.2,-0.3,40", "--density=0.8", "--founded=50"],
    2: ["--frame=-0.5,0.7,-100", "--density=0.3", "--founded=20"],
}
DRIFT_M = 0.05
WAIT_S = 180.0


def origin_of(true: Pose, own: tuple[float, float, float]) -> tuple[float, float]:
    """Where the origin of the frame lies in which a robot at `true` believes it is at `own`."""
    ox, oy, oth = own
    turn = true.theta - oth
    return (
        true.x - (math.cos(turn) * ox - math.sin(turn) * oy),
        true.y - (math.sin(turn) * ox + math.cos(turn) * oy),
    )


def frame_origin(world: RunningWorld, robot_id: int) -> tuple[float, float]:
    """Where a robot's own-frame origin (its cluster point) is in the arena now."""
    return origin_of(world.sim.arena.robot_pose(robot_id), world.sim.odometry(robot_id))


async def run_meeting(
    world: RunningWorld, launch: RecordingLauncher, extra: list[str]
) -> dict[int, dict[str, str]]:
    common = ["--world", world.keys.world, "--connect", world.endpoint, *extra]
    for rid, args in ROBOTS.items():
        await launch.spawn(
            f"robot {rid}", "tests.clustering.meeting_robot", ["--id", str(rid), *common, *args]
        )
    await poll(
        lambda: all(
            world.sim.robots.get(r) and world.sim.robots[r].status == ALIVE for r in ROBOTS
        ),
        timeout=WAIT_S,
    )
    await world.admin(world.client(), "resume")
    results = {}
    for rid in ROBOTS:
        line = await launch.wait_line(f"robot {rid}", '"communicate"', timeout=WAIT_S)
        results[rid] = json.loads(line[line.index("{") :])
    return results


@pytest.mark.slow
@pytest.mark.timeout(400)
@pytest.mark.parametrize(
    "rule, winner, loser",
    [("denser", 1, 2), ("older", 2, 1)],  # robot 1's point is denser, robot 2's older
)
async def test_two_robot_processes_meet_and_share_one_cluster_point(
    world_factory, launcher, rule: str, winner: int, loser: int
) -> None:  # type: ignore[no-untyped-def]
    world: RunningWorld = await world_factory(ARENA, start_paused=True, straggler_timeout=15.0)
    results = await run_meeting(world, launcher, [f"--rule={rule}"])
    assert {results[1]["explore"], results[2]["explore"]} <= {"robot found", "stalled"}, results
    assert results[winner]["communicate"] == "done", results
    assert results[loser]["communicate"] == "new cluster point", results
    # The winner keeps its frame, up to the drift of its dead reckoning.
    x, y, th = (float(v) for v in ROBOTS[winner][0].split("=")[1].split(","))
    kept = origin_of(ARENA.robot_starts[winner], (x, y, math.radians(th)))
    drift = math.dist(kept, frame_origin(world, winner))
    gap = math.dist(frame_origin(world, winner), frame_origin(world, loser))
    print(f"rule {rule}: winner's origin drifted {drift:.3f} m, origins {gap:.3f} m apart")
    assert drift < DRIFT_M
    assert gap < TOLERANCE_M, results
