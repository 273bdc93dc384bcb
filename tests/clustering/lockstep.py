"""A lockstep world with one robot and its SIR, for the behaviour tests on walls and crowds."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable

import numpy as np

from clustering.behavior import Result, Status
from clustering.cluster import ClusterPoint
from clustering.pusher import Pusher
from clustering.sir import SIR
from clustering.vision import default_tables
from robotics.runtime import Devices
from tests.helpers import RunningWorld
from tests.robotics.conftest import RobotFactory
from world.model import NoiseModel, Pose, Scenario


def rotated(v: tuple[float, float], angle: float, to: tuple[float, float]) -> tuple[float, float]:
    """`to` plus `v` turned by `angle` radians."""
    x, y = to
    c, s = math.cos(angle), math.sin(angle)
    return x + c * v[0] - s * v[1], y + s * v[0] + c * v[1]


async def lockstep_sir(
    world_factory: Callable[..., Awaitable[RunningWorld]],
    robot_factory: RobotFactory,
    cubes: tuple[Pose, ...],
    pose: tuple[float, float, float],
    others: tuple[tuple[float, float], ...] = (),
) -> tuple[RunningWorld, Devices, SIR, asyncio.Task[None]]:
    """A noiseless 2x2 m lockstep world and robot 1 at `pose` (x, y, degrees), with its SIR
    running and polled once; the caller cancels the task.  Robots 2, 3, ... stand idle at
    `others`."""
    scenario = Scenario(width=2.0, height=2.0, noise=NoiseModel.off(), cubes=cubes)
    world = await world_factory(scenario)
    devices = await robot_factory(world, 1, pose=(pose[0], pose[1], math.radians(pose[2])))
    for robot_id, (x, y) in enumerate(others, start=2):
        await robot_factory(world, robot_id, pose=(x, y, 0.0))
    sir = SIR(devices, default_tables())
    sir_task = asyncio.create_task(sir.run())
    await sir.poll()
    return world, devices, sir, sir_task


async def run_pusher(
    devices: Devices,
    sir: SIR,
    sir_task: asyncio.Task[None],
    start: tuple[float, float, float],
    point: tuple[float, float],
    cluster_type: type[ClusterPoint] = ClusterPoint,
    density: float = 10.0,
) -> Result:
    """One Pusher run on the cube robot 1 sees from `start`, pushing to a cluster point at
    `point` in the arena (`cluster_at`); SIR's task is cancelled after."""
    try:
        cluster = await cluster_at(devices, sir, start, point, cluster_type, density)
        assert await sir.look() is not None
        status = Status(devices.robot_id, "implicit")
        return await Pusher(devices, sir, cluster, status, np.random.default_rng(1)).run()
    finally:
        sir_task.cancel()


async def cluster_at(
    devices: Devices,
    sir: SIR,
    start: tuple[float, float, float],
    point: tuple[float, float],
    cluster_type: type[ClusterPoint] = ClusterPoint,
    density: float = 10.0,
) -> ClusterPoint:
    """A cluster point at `point` in the arena, for a robot that has not moved from `start`
    (x, y, degrees); by default dense enough that the scans of a test do not replace it."""
    here = sir.pose
    turn = math.radians(here.theta_deg - start[2])
    gx, gy = rotated((point[0] - start[0], point[1] - start[1]), turn, (here.x, here.y))
    cluster = cluster_type()
    await cluster.adopt(devices, sir, gx, gy, density, founded_at=devices.timer.now())
    return cluster
