"""The message of one-on-one communication (thesis 4.6, 6.2.4) and the rules applied to it.

After a collision a robot broadcasts a Hello: its pose in its own frame, its compass
heading, the range at which it sees the robot it faces, and its cluster point (density
and age).  Only robots that are themselves communicating send one, so a Hello is also the
reply to the others'.  Messages carry the sender id and a version in the radio envelope;
a body that does not parse is counted and ignored, never acted on.
"""

from __future__ import annotations

import enum
import logging
from collections import Counter, deque
from dataclasses import dataclass
from typing import Any

from clustering.cluster import MIN_RADIUS_M
from clustering.framesync import Sighting
from clustering.sir import Pose2
from robotics.radio import Message, Radio
from world.errors import PayloadError
from world.protocol import get_float, get_pose, get_str

log = logging.getLogger("swarm.robot")
KIND = "hello"
RECENT = 32
"""Hellos kept for the Communicator; more than any meeting can produce."""
CALL_FRESH_S = 1.0
"""A Hello this recent is a call that a robot may still answer (`HelloInbox.calls`)."""
BOUND_M = 1e3
"""Largest coordinate or range a peer may claim (a frame drifts, but not by a kilometre)."""


class Rule(enum.Enum):
    """Which of two cluster points becomes the common one."""

    DENSER = "denser"
    """Thesis 6.2.4: the higher density estimate wins."""
    OLDER = "older"
    """Iske and Rueckert 2001 (thesis 2.9, 6.2.2): the earlier founded point wins."""


@dataclass(frozen=True)
class Standing:
    """What two robots compare: a cluster point, as far as it is known."""

    robot_id: int
    known: bool
    density: float
    founded_at: float

    def key(self, rule: Rule) -> tuple[bool, float, int]:
        """Greater wins; a known point beats none, and the lower id breaks a tie, so both
        robots reach the same verdict from the same two standings."""
        merit = self.density if rule is Rule.DENSER else -self.founded_at
        return (self.known, merit, -self.robot_id)


def beats(a: Standing, b: Standing, rule: Rule) -> bool:
    return a.key(rule) > b.key(rule)


@dataclass(frozen=True)
class Hello:
    sender: int
    t_sent: float
    sighting: Sighting
    range_m: float
    """Centre-to-centre distance to the robot the sender faces."""
    standing: Standing
    still_until: float
    still_since: float
    """The sender's centre stays put from `still_since` to `still_until` (it only turns on
    the spot), so a range measured in between is a range to where the Hello says it is."""
    radius_m: float = MIN_RADIUS_M
    """Extent of the sender's cluster (`ClusterPoint.radius`)."""

    def body(self) -> dict[str, Any]:
        p = self.sighting.pose
        return {
            "kind": KIND,
            "pose": [p.x, p.y, p.theta_deg],
            "compass": self.sighting.compass_deg,
            "range": self.range_m,
            "known": self.standing.known,
            "density": self.standing.density,
            "founded": self.standing.founded_at,
            "until": self.still_until,
            "since": self.still_since,
            "radius": self.radius_m,
        }


def parse_hello(msg: Message) -> Hello:
    """A Hello from a radio message; PayloadError if the body is not one."""
    b = msg.body
    if get_str(b, "kind", max_len=16) != KIND:
        raise PayloadError(f"not a {KIND}")
    x, y, th = get_pose(b, "pose", bound=BOUND_M)
    known = b.get("known")
    if not isinstance(known, bool):
        raise PayloadError("field 'known' must be true or false")
    standing = Standing(
        msg.sender,
        known,
        get_float(b, "density", lo=0.0, hi=3.0),
        get_float(b, "founded", lo=0.0, hi=1e12),
    )
    return Hello(
        msg.sender,
        msg.t_sent,
        Sighting(Pose2(x, y, th), get_float(b, "compass", lo=-360.0, hi=360.0)),
        get_float(b, "range", lo=0.0, hi=BOUND_M),
        standing,
        get_float(b, "until", lo=0.0, hi=1e12),
        get_float(b, "since", lo=0.0, hi=1e12),
        get_float(b, "radius", lo=0.0, hi=BOUND_M),
    )


def identify_partner(replies: list[Hello]) -> Hello | None:
    """The single-reply rule (6.2.4): exactly one robot answered, so it is the one we hit.
    No answer, or answers from several robots, and we cannot tell who it was: abort.
    Repeats from one robot are one reply; its latest counts."""
    senders = {h.sender for h in replies}
    if len(senders) != 1:
        return None
    return max(replies, key=lambda h: h.t_sent)


class HelloInbox:
    """Task: drains the radio all the time, keeping the latest Hellos for the Communicator.

    Draining keeps the radio's bounded inbox from filling with stale messages between
    meetings; anything that is not a well-formed Hello is counted in `rejected`.  It is a
    fourth task beside UI, SIR and the Commander, where the thesis' case 2 ran three
    threads (docs/decisions.md, "Case 2 runs a fourth task, the Hello inbox")."""

    def __init__(self, radio: Radio) -> None:
        self.radio = radio
        self.recent: deque[Hello] = deque(maxlen=RECENT)
        self.rejected: Counter[str] = Counter()

    def since(self, t: float) -> list[Hello]:
        return [h for h in self.recent if h.t_sent >= t]

    def calls(self, now: float) -> list[Hello]:
        """Hellos of robots listening still: sent within CALL_FRESH_S, their window open."""
        return [h for h in self.since(now - CALL_FRESH_S) if h.still_until >= now]

    def take(self, msg: Message) -> None:
        try:
            self.recent.append(parse_hello(msg))
        except PayloadError as exc:
            self.rejected["malformed"] += 1
            log.debug("robot %d: ignored a message from %d: %s", self.radio.id, msg.sender, exc)

    async def run(self) -> None:
        while True:
            msg = await self.radio.receive()
            if msg is not None:
                self.take(msg)
