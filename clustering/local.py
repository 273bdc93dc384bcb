"""Strategies `local` (thesis case 2, 4.6, 6.2.4) and `age` (Iske and Rueckert 2001).

The implicit strategy plus the Communicator: meeting a robot while exploring (a
collision, 6.2.4, an obstacle coming closer, clustering.closing, or a call from the
robot beside, clustering.communicator) leads to communicating, then to avoiding.  The
priority avoidance > pushing > communication > exploration (6.1) holds: a push is never
broken off to talk, and a collision while pushing is avoided as before.  `local` lets the
denser cluster point win a meeting, `age` the older one; under `age` a robot also keeps
its point against denser spots (`FirstClusterPoint`).  Robots may start anywhere: the
meeting itself synchronises their frames (clustering.framesync).
"""

from __future__ import annotations

from collections.abc import Coroutine
from functools import partial
from typing import Any

from clustering import implicit
from clustering.behavior import Result, Status
from clustering.closing import ClosingWatch
from clustering.cluster import ClusterPoint
from clustering.commander import Commander
from clustering.communicator import Communicator, answer_call
from clustering.hello import HelloInbox, Rule
from robotics.runtime import Devices

MEETING = {Result.STALLED, Result.ROBOT_FOUND}
"""Explorer results that probably mean another robot: a collision the PSDs did not
foresee, or an obstacle that comes towards the robot (clustering.closing)."""


class FirstClusterPoint(ClusterPoint):
    """The cluster point of the age rule: once founded, only an older one replaces it.

    With the age rule "all robots would push newly found cubes to the first discovered
    cube", which gives "a well-defined common cluster point" (thesis 6.2.2).  A Pusher
    that also took a denser spot (6.2.3 step 3) founded a young point there, which then
    lost every meeting to an older one: its robot went back and forth between two
    clusters (docs/communication.md, "A shared point does not stay shared")."""

    def takes(self, value: float) -> bool:
        return value > 0.0 and not self.known


def transition(current: str, result: Result) -> str:
    if current == "explore" and result in MEETING:
        return "communicate"
    if current == "communicate":
        return "avoid"
    return implicit.transition(current, result)


def communicating_tasks(
    devices: Devices, status: Status, seed: int, rule: Rule
) -> list[Coroutine[Any, Any, None]]:
    inbox = HelloInbox(devices.radio)
    parts = implicit.build_parts(
        devices,
        status,
        seed,
        cluster=FirstClusterPoint() if rule is Rule.OLDER else ClusterPoint(),
        watch=ClosingWatch(),
        called=partial(answer_call, inbox),
    )
    parts.behaviors["communicate"] = Communicator(
        devices, parts.sir, parts.cluster, status, inbox, rule
    )
    commander = Commander(devices, status, parts.behaviors, "explore", transition)
    return [parts.sir.run(), inbox.run(), commander.run()]


def local_tasks(devices: Devices, status: Status, seed: int) -> list[Coroutine[Any, Any, None]]:
    return communicating_tasks(devices, status, seed, Rule.DENSER)


def age_tasks(devices: Devices, status: Status, seed: int) -> list[Coroutine[Any, Any, None]]:
    return communicating_tasks(devices, status, seed, Rule.OLDER)
