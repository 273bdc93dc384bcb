"""A lockstep world with one robot and its SIR, for the behaviour tests on walls and crowds."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable

from clustering.cluster import ClusterPoint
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
) -> tuple[RunningWorld, Devices, SIR, asyncio.Task[None]]:
    """A noiseless 2x2 m lockstep world and robot 1 at `pose` (x, y, degrees), with its SIR
    running and polled once; the caller cancels the task."""
    scenario = Scenario(width=2.0, height=2.0, noise=NoiseModel.off(), cubes=cubes)
    world = await world_factory(scenario)
    devices = await robot_factory(world, 1, pose=(pose[0], pose[1], math.radians(pose[2])))
    sir = SIR(devices, default_tables())
    sir_task = asyncio.create_task(sir.run())
    await sir.poll()
    return world, devices, sir, sir_task


async def cluster_at(
    devices: Devices, sir: SIR, start: tuple[float, float, float], point: tuple[float, float]
) -> ClusterPoint:
    """A cluster point at `point` in the arena, for a robot that has not moved from `start`
    (x, y, degrees); dense enough that the scans of a test do not replace it."""
    here = sir.pose
    turn = math.radians(here.theta_deg - start[2])
    gx, gy = rotated((point[0] - start[0], point[1] - start[1]), turn, (here.x, here.y))
    cluster = ClusterPoint()
    await cluster.adopt(devices, sir, gx, gy, 10.0, founded_at=devices.timer.now())
    return cluster
