"""The Broadcaster on the real radio and clock: one robot broadcasts, and when it dies the
next one takes over with the same cluster point (thesis 5.3, 4.7).

Three robots, each with its own Zenoh session, Radio and Timer against a real
world server, run only their Broadcaster tasks.  Robot 3 holds a dense cluster point; robot 1
(the lowest id) must be elected and announce it.  Then robot 1's task is cancelled, its
heartbeats stop, and robot 2 must announce the same point.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from clustering.broadcaster import Broadcaster, BroadcastNode, Point, SharedFrameClusterPoint
from tests.clustering.lockstep import lockstep_sir
from tests.helpers import RunningWorld
from tests.robotics.support import EMPTY, poll

DENSE = Point(0.4, -0.3, 0.7, 12.0)
WAIT_S = 120.0


def holding(point: Point) -> SharedFrameClusterPoint:
    cluster = SharedFrameClusterPoint()
    cluster.known, cluster.density, cluster.adopted_at = True, point.density, point.founded_at
    cluster.origin = (point.x, point.y)
    return cluster


@pytest.mark.slow
@pytest.mark.timeout(300)
async def test_the_broadcaster_is_elected_and_replaced_with_the_point_retained(
    world_factory, robot_factory
) -> None:  # type: ignore[no-untyped-def]
    # Realtime: in-process robots share the test's event loop, which lockstep would need idle.
    world: RunningWorld = await world_factory(EMPTY, mode="realtime", speed=2.0)
    robots = {rid: await robot_factory(world, rid) for rid in (1, 2, 3)}
    clusters = {1: SharedFrameClusterPoint(), 2: SharedFrameClusterPoint(), 3: holding(DENSE)}
    broadcasters = {rid: Broadcaster(d, clusters[rid]) for rid, d in robots.items()}
    tasks = {rid: asyncio.create_task(b.run()) for rid, b in broadcasters.items()}
    nodes = {rid: b.node for rid, b in broadcasters.items()}

    def now() -> float:
        return robots[2].timer.now()

    try:
        await poll(lambda: nodes[1].leading(now()) and nodes[1].best == DENSE, timeout=WAIT_S)
        await poll(lambda: nodes[2].best == DENSE and nodes[3].best == DENSE, timeout=WAIT_S)
        assert not nodes[2].leading(now()) and not nodes[3].leading(now())
        tasks[1].cancel()  # the broadcaster fails
        died_at = now()
        await poll(lambda: nodes[3].election.leader(now()) == 2, timeout=WAIT_S)
        assert nodes[2].leading(now()) and nodes[3].best == DENSE  # the point is retained
        assert now() - died_at < 30.0  # a timeout and a period or two of simulated time
        assert all(b.radio.stats["malformed"] == 0 for b in broadcasters.values())
    finally:
        for task in tasks.values():
            task.cancel()
        await asyncio.gather(*tasks.values(), return_exceptions=True)


async def test_a_drift_correction_keeps_the_announced_point_held(
    world_factory, robot_factory
) -> None:  # type: ignore[no-untyped-def]
    """A robot holding the announced point corrects its frame by 0.35 m (a wall in view, or
    the centre of density): its push target moves, the point it holds in the common frame
    does not, so it is not told to adopt the announced point again.  A new point does move."""
    _, devices, sir, sir_task = await lockstep_sir(
        world_factory, robot_factory, (), (1.0, 1.0, 0.0)
    )
    try:
        cluster = SharedFrameClusterPoint()
        await cluster.adopt(devices, sir, 0.4, -0.3, 0.7, 12.0)
        node = BroadcastNode(devices.robot_id, 0.0)
        node.best = cluster.point()
        before = sir.pose
        assert await cluster.move(devices, sir, 0.35, 0.0) == (0.35, 0.0)
        await sir.poll()
        assert math.isclose(sir.pose.x, before.x - 0.35, abs_tol=1e-3)  # the frame moved
        assert cluster.point() == node.best and node.wanted(cluster.point()) is None
        await cluster.adopt(devices, sir, 0.5, 0.0, 0.9, 20.0)  # a denser spot: a new point
        assert cluster.point() == Point(0.9, -0.3, 0.9, 20.0)
    finally:
        sir_task.cancel()
