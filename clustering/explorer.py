"""Explorer (thesis 6.2.5): drive straight, turn away from obstacles and from the own cluster.

It returns when a cube is seen (outside the own cluster), when the wheels stall, or when
another robot is probably met (it comes closer, or it calls this one on the radio).
Turning away from an obstacle goes on until every PSD is free; a trapped robot slowly
lowers the obstacle threshold.  The own cluster point is avoided, except after the cycles
c-o-c, c-s-o-c, c-o-s-c or c-s-o-s-c (c: cluster-point avoidance, o: obstacle avoidance,
s: straight driving), which allow crossing it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Awaitable, Callable

import numpy as np

from clustering import motion
from clustering.behavior import Behavior, Result, Status
from clustering.closing import ClosingWatch
from clustering.cluster import ClusterPoint
from clustering.sir import SIR
from robotics.runtime import Devices

CRUISE_MPS = 0.2
OBSTACLE_M = 0.15
MIN_OBSTACLE_M = 0.07
THRESHOLD_DECAY = 0.85
AVOID_CLUSTER_M = 0.35
STRAIGHT_EVENT_M = 0.15
CROSSING_S = 6.0
TURN_STEP_DEG = 30.0
FRESH_S = 0.5
CYCLES = (("c", "o", "c"), ("c", "s", "o", "c"), ("c", "o", "s", "c"), ("c", "s", "o", "s", "c"))


def crossing_cycle(events: tuple[str, ...]) -> bool:
    """True when the recent events end in one of the cycles that allow crossing (6.2.5)."""
    return any(events[-len(c) :] == c for c in CYCLES)


class Explorer(Behavior):
    name = "Explorer"

    def __init__(
        self,
        d: Devices,
        sir: SIR,
        cluster: ClusterPoint,
        status: Status,
        rng: np.random.Generator,
        watch: ClosingWatch | None = None,
        called: Callable[[Devices, SIR], Awaitable[bool]] | None = None,
    ) -> None:
        self.d, self.sir, self.cluster, self.status, self.rng = d, sir, cluster, status, rng
        self.watch = watch
        """Set by the communicating strategies: return ROBOT_FOUND on a moving obstacle."""
        self.called = called
        """Set by them too: return ROBOT_FOUND when the robot beside this one calls it."""
        self.trace: deque[str] = deque(maxlen=5)
        self.cross_until = -math.inf
        self.threshold = OBSTACLE_M

    def _note(self, event: str) -> None:
        self.trace.append(event)
        if event == "c" and crossing_cycle(tuple(self.trace)):
            self.cross_until = self.d.timer.now() + CROSSING_S
            self.trace.clear()

    def _cube_worth_pushing(self) -> bool:
        cube = self.sir.cube
        if cube is None or cube.t < self.d.timer.now() - FRESH_S:
            return False
        return not self.cluster.holds(cube.x, cube.y)

    async def run(self) -> Result:
        d, sir = self.d, self.sir
        await d.drive.set_speed(CRUISE_MPS, 0.0)
        await sir.poll()
        start = sir.pose
        if self.watch is not None:
            self.watch.reset()
        while True:
            await sir.fresh()
            assert sir.psd is not None
            if sir.stalled:
                await d.drive.stop()
                return Result.STALLED
            if self.watch is not None and self.watch.robot_ahead(sir.pose, sir.psd.front):
                await d.drive.stop()
                return Result.ROBOT_FOUND
            if self.called is not None and await self.called(d, sir):
                await d.drive.stop()
                return Result.ROBOT_FOUND
            if self._cube_worth_pushing():
                await d.drive.stop()
                return Result.CUBE_FOUND
            pose = sir.pose
            if pose.distance(start.x, start.y) > STRAIGHT_EVENT_M and (
                not self.trace or self.trace[-1] != "s"
            ):
                self.trace.append("s")
            if min(sir.psd.front, sir.psd.left, sir.psd.right) < self.threshold:
                self._note("o")
                ended = await self._turn_until_free()
                if ended is not None:
                    return ended
            elif self._heading_into_cluster():
                self._note("c")
                away = 1.0 if pose.bearing_deg(0.0, 0.0) < 0 else -1.0
                await motion.turn(d, sir, away * float(self.rng.uniform(90, 150)))
            else:
                continue
            await d.drive.set_speed(CRUISE_MPS, 0.0)
            await sir.poll()
            start = sir.pose

    def _heading_into_cluster(self) -> bool:
        if not self.cluster.known or self.d.timer.now() < self.cross_until:
            return False
        pose = self.sir.pose
        return pose.distance(0.0, 0.0) < AVOID_CLUSTER_M and abs(pose.bearing_deg(0.0, 0.0)) < 60

    async def _turn_until_free(self) -> Result | None:
        """Turn away until every PSD reads beyond the threshold, lowering it when trapped;
        None when free, else why the Explorer ends (a stall, or a robot calling).

        A robot that met another turns away from it here; a call from that robot comes
        while it turns, and once it has turned, the caller is out of its PSDs' view."""
        d, sir = self.d, self.sir
        assert sir.psd is not None
        side = 1.0 if sir.psd.right < sir.psd.left else -1.0
        turned = 0.0
        while True:
            if await motion.turn(d, sir, side * TURN_STEP_DEG) is motion.Outcome.STALLED:
                return Result.STALLED
            if self.called is not None and await self.called(d, sir):
                await d.drive.stop()
                return Result.ROBOT_FOUND
            turned += TURN_STEP_DEG
            assert sir.psd is not None
            if min(sir.psd.front, sir.psd.left, sir.psd.right) >= self.threshold:
                self.threshold = OBSTACLE_M
                return None
            if turned >= 360.0:
                self.threshold = max(MIN_OBSTACLE_M, self.threshold * THRESHOLD_DECAY)
                turned = 0.0


class Avoider(Behavior):
    """Back up and turn away from the obstacle (thesis 4.5, 5.3)."""

    name = "Avoider"

    def __init__(self, d: Devices, sir: SIR, rng: np.random.Generator) -> None:
        self.d, self.sir, self.rng = d, sir, rng

    async def run(self) -> Result:
        d, sir = self.d, self.sir
        await motion.straight(d, sir, -0.10, 0.15)
        await sir.poll()
        assert sir.psd is not None
        side = 1.0 if sir.psd.right < sir.psd.left else -1.0
        await motion.turn(d, sir, side * float(self.rng.uniform(90, 160)))
        return Result.DONE
