"""Strategy `broadcast` (thesis case 1, 4.7, 5.3): one robot tells its vicinity the densest point.

All robots start from one common point with one heading (`swarm-demo --common-start`,
`swarm-robot --start-offset`), so their dead-reckoned frames coincide and a point can be
told as plain coordinates.  Each robot keeps its cluster point at the origin of its own
frame (6.1.1); `SharedFrameClusterPoint` remembers where that origin lies in the common
frame.  The Broadcaster task elects one broadcaster (clustering.election); the others
report their cluster points to it, and it announces the densest it knows, which is also
its heartbeat.  Every robot adopts the announced point, so every robot holds it, and the
point survives the broadcaster: the next one announces the same point (5.3).  A robot's
own point must be clearly denser than the announced one (the Pusher's margin) to be kept
and reported instead.  The point is adopted between behaviours, never under a running
one, whose targets are in the old frame.  docs/communication.md answers the thesis'
concerns about central coordination (N210/N120), locality (N112) and initialisation (N310W).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Coroutine
from dataclasses import dataclass
from typing import Any

from clustering import implicit
from clustering.behavior import Behavior, Result, Status
from clustering.cluster import ADOPT_MARGIN, MIN_RADIUS_M, ClusterPoint
from clustering.commander import Commander
from clustering.election import Election
from clustering.sir import SIR
from robotics.runtime import Devices
from world.errors import PayloadError
from world.protocol import get_float, get_str

log = logging.getLogger("swarm.robot")
PERIOD_S = 2.0
"""Between two announcements (the broadcaster's heartbeats)."""
TIMEOUT_S = 4 * PERIOD_S
"""No heartbeat for this long: the broadcaster is gone.  Four missed in a row at 30 % loss
happen about once in 120 timeouts; a needless claim is settled within one period anyway."""
REPORT_S = 10.0
"""Between two reports of a robot's own cluster point to the broadcaster."""
SAME_M = 0.30
"""Two points this close are one cluster (dead reckoning drifts apart by about this much)."""
READING_S = 3 * REPORT_S
"""A robot's density reading older than this (three reports missed) is forgotten: the
robot died, or holds another point now, and the cluster has grown since."""
RECEIVE_S = 0.5
BOUND_M = 1e3


@dataclass(frozen=True)
class Point:
    """A cluster point in the common frame."""

    x: float
    y: float
    density: float
    founded_at: float

    def near(self, other: Point) -> bool:
        return math.hypot(self.x - other.x, self.y - other.y) < SAME_M

    def body(self, kind: str) -> dict[str, Any]:
        return {
            "kind": kind,
            "point": [self.x, self.y],
            "density": self.density,
            "founded": self.founded_at,
        }


def parse_point(body: dict[str, Any]) -> Point | None:
    """The point of an announcement or report (None: a heartbeat without one)."""
    xy = body.get("point")
    if xy is None:
        return None
    if not isinstance(xy, list) or len(xy) != 2:
        raise PayloadError("field 'point' must be [x, y] or null")
    coords = {"x": xy[0], "y": xy[1]}
    return Point(
        get_float(coords, "x", lo=-BOUND_M, hi=BOUND_M),
        get_float(coords, "y", lo=-BOUND_M, hi=BOUND_M),
        get_float(body, "density", lo=0.0, hi=3.0),
        get_float(body, "founded", lo=0.0, hi=1e12),
    )


class SharedFrameClusterPoint(ClusterPoint):
    """A cluster point that also knows where the own frame's origin is in the common frame.

    `ClusterPoint.adopt` moves the origin by (gx, gy) and keeps the heading, so the
    origin's common-frame position is the sum of the adoptions.  Corrections
    (`ClusterPoint.move`) do not count: they re-base the frame and keep the point's place
    in the common frame.  Moving that place too would take the robot's point away from
    the announced one, and once more than SAME_M apart, the next behaviour would adopt the
    announced point again and undo the correction: a point announced at a wall then kept
    every robot pushing its cubes into that wall."""

    origin: tuple[float, float]

    def __init__(self) -> None:
        super().__init__()
        self.origin = (0.0, 0.0)

    async def adopt(
        self,
        d: Devices,
        sir: SIR,
        gx: float,
        gy: float,
        density_value: float,
        founded_at: float,
        radius: float | None = None,
    ) -> None:
        await super().adopt(d, sir, gx, gy, density_value, founded_at, radius)
        self.origin = (self.origin[0] + gx, self.origin[1] + gy)

    def point(self) -> Point | None:
        if not self.known:
            return None
        return Point(*self.origin, self.density, self.adopted_at)


Outgoing = tuple[int | None, dict[str, Any]]
"""(receiver, body); receiver None is a broadcast."""


class BroadcastNode:
    """The Broadcaster's decisions, without radio or clock (tested on their own)."""

    def __init__(self, robot_id: int, now: float) -> None:
        self.id = robot_id
        self.election = Election(robot_id, now, TIMEOUT_S)
        self.best: Point | None = None
        """Leading: the densest point known.  Following: the broadcaster's last word."""
        self.next_announce = now
        self.last_report = -math.inf
        self.readings: dict[int, tuple[float, float]] = {}
        """Leading: when each robot last reported the best point's cluster, and its density."""
        self.rejected: Counter[str] = Counter()

    def leading(self, now: float) -> bool:
        return self.election.leading(now)

    def receive(self, sender: int, body: dict[str, Any], now: float) -> None:
        try:
            kind = get_str(body, "kind", max_len=16, choices=("announce", "report"))
            point = parse_point(body)
        except PayloadError as exc:
            self.rejected["malformed"] += 1
            log.debug("robot %d: ignored a message from %d: %s", self.id, sender, exc)
            return
        if kind == "announce":
            self.election.announced(sender, now)
            if self.election.leader(now) == sender:
                self.best = point
                self.readings = {} if point is None else {sender: (now, point.density)}
        elif point is not None and self.leading(now):
            self.consider(sender, point, now)

    def consider(self, sender: int, point: Point, now: float) -> None:
        """A broadcaster's rule: keep the densest cluster, at a fixed place, with the mean
        of the latest density each robot holding it read in the last READING_S.

        A report near the best point is the same cluster, seen from another spot and
        dead-reckoned in another robot's frame: it neither moves the point nor sets its
        density alone.  Were one reading to do both, the announced point would hop with
        every report, each hop re-basing every robot farther than SAME_M from it; and
        since readings of one cluster vary by a factor of two or more, a low one would let
        any other cluster take over (docs/communication.md).  A new point must be
        ADOPT_MARGIN denser (docs/decisions.md, "A denser spot must beat the own cluster
        by 1.1x")."""
        best = self.best
        if best is not None and point.near(best):
            self.readings[sender] = (now, point.density)
            recent = [v for t, v in self.readings.values() if now - t <= READING_S]
            density = sum(recent) / len(recent)
            self.best = Point(best.x, best.y, density, min(best.founded_at, point.founded_at))
        elif best is None or point.density > best.density * ADOPT_MARGIN:
            self.best = point
            self.readings = {sender: (now, point.density)}

    def outgoing(self, now: float, own: Point | None) -> list[Outgoing]:
        if self.leading(now):
            if own is not None:
                self.consider(self.id, own, now)
            if now < self.next_announce:
                return []
            self.next_announce = now + PERIOD_S
            body = self.best.body("announce") if self.best else {"kind": "announce", "point": None}
            return [(None, body)]
        leader = self.election.leader(now)
        if leader is None or own is None:
            return []
        # A point the broadcaster does not know yet (clearly denser than its word) is
        # reported at once, then every period until it is announced.
        unheard = self.best is not None and not own.near(self.best) and self.wanted(own) is None
        if now - self.last_report < (PERIOD_S if unheard else REPORT_S):
            return []
        self.last_report = now
        return [(leader, own.body("report"))]

    def wanted(self, own: Point | None) -> Point | None:
        """The point this robot should adopt: the announced one, unless it holds that one
        already or its own is clearly denser (then it reports its own instead)."""
        best = self.best
        if best is None:
            return None
        if own is not None and (own.near(best) or own.density > best.density * ADOPT_MARGIN):
            return None
        return best


class Adopting(Behavior):
    """A behaviour that first takes over the point the Broadcaster wants adopted."""

    def __init__(
        self,
        inner: Behavior,
        d: Devices,
        sir: SIR,
        cluster: SharedFrameClusterPoint,
        node: BroadcastNode,
    ) -> None:
        self.inner, self.d, self.sir, self.cluster, self.node = inner, d, sir, cluster, node
        self.name = inner.name

    async def run(self) -> Result:
        want = self.node.wanted(self.cluster.point())
        if want is not None:
            ox, oy = self.cluster.origin
            await self.cluster.adopt(
                self.d,
                self.sir,
                want.x - ox,
                want.y - oy,
                want.density,
                want.founded_at,
                MIN_RADIUS_M,
            )
        return await self.inner.run()


class Broadcaster:
    """Task: carry the node's messages over the radio, in simulated time."""

    def __init__(self, devices: Devices, cluster: SharedFrameClusterPoint) -> None:
        self.radio, self.d, self.cluster = devices.radio, devices, cluster
        self.node = BroadcastNode(devices.robot_id, devices.timer.now())

    async def run(self) -> None:
        timer = self.d.timer
        while True:
            msg = await self.radio.receive(timeout=RECEIVE_S)
            now = timer.now()
            if msg is not None:
                self.node.receive(msg.sender, msg.body, now)
            for to, body in self.node.outgoing(now, self.cluster.point()):
                if to is None:
                    self.radio.broadcast(body)
                else:
                    self.radio.send(to, body)


def broadcast_tasks(devices: Devices, status: Status, seed: int) -> list[Coroutine[Any, Any, None]]:
    cluster = SharedFrameClusterPoint()
    parts = implicit.build_parts(devices, status, seed, cluster)
    broadcaster = Broadcaster(devices, cluster)
    behaviors: dict[str, Behavior] = {
        name: Adopting(b, devices, parts.sir, cluster, broadcaster.node)
        for name, b in parts.behaviors.items()
    }
    commander = Commander(devices, status, behaviors, "explore", implicit.transition)
    return [parts.sir.run(), broadcaster.run(), commander.run()]
