"""Communicator (thesis 4.6, 5.3, 6.2.4): after a collision, agree on one cluster point.

Only robots collide unseen (walls show on the PSDs in time), so a robot that stalls
probably hit another robot; so does one that sees an obstacle come towards it
(clustering.closing).  It backs off out of the PSDs' blind range or closes in to where
they are accurate, turns to face the nearest obstacle, and checks with the camera that it
is a robot (clustering.bodies).  It measures the range and broadcasts a Hello (its pose,
compass heading, range and cluster point), repeated once against loss, and listens
meanwhile.  Exactly one robot answering identifies the partner; none or several abort.
Answers that do not fit a meeting with this robot are not counted: a partner faces us
(opposite compass headings) at the range we see.  The rule (denser, or older) picks the
winner; both robots apply it to the same two standings, so only the loser acts: it
re-bases its frame onto the winner's (framesync), and from then on both push to the same
point.  Neither waits for the other's consent, so a lost message costs a missed meeting,
never two robots holding each other's old points.

Four additions to 6.2.4 make meetings happen in a crowded arena (docs/communication.md,
"Why meetings failed"): an exploring robot answers a call (`answer_call`) when the
caller faces an obstacle beside it at the range it sees that obstacle, since often only
one of two robots notices a meeting; the camera check keeps robots facing walls from
calling or answering; a robot that the PSDs missed but the camera sees is turned to
(`_face_body`); and replies are counted only if they fit, since a third robot near by
may meet one of the two at the same time.  An answer comes a couple of seconds after
the call, so a caller listens WINDOW_S, and measures its range again if the partner
stopped after it measured: the loser needs a range to where the winner's Hello says it is.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import numpy.typing as npt

from clustering import bodies, motion
from clustering.behavior import Behavior, Result, Status
from clustering.cluster import ClusterPoint
from clustering.framesync import (
    Sighting,
    circular_mean_deg,
    facing_each_other,
    facing_offset_deg,
    into_partner_frame,
)
from clustering.hello import Hello, HelloInbox, Rule, Standing, beats, identify_partner
from clustering.sir import SIR
from robotics.runtime import Devices

log = logging.getLogger("swarm.robot")
TOUCHING_M = 0.08
BACK_OFF_M = 0.08
"""Touching robots read too far on the PSDs (thesis 2.1); backing off this much puts the
partner beyond the sensors' 6 cm blind range, whether or not it backs off too."""
GAP_M = 0.12
"""A robot met farther away is closed in on to this gap, where the PSDs are accurate."""
SPEED = 0.15
SWEEP_DEG = (-20.0, 0.0, 20.0)
"""Headings from which the three PSDs look round: -60 to +60 degrees in 20 degree steps."""
PSD_AXES_DEG = (0.0, 40.0, -40.0)
"""Front, front-left and front-right sensor axes (the EyeBot's, thesis 2.1)."""
PARTNER_MAX_M = 0.35
"""Nearest obstacle farther than this after backing off: the collision was not with a robot."""
ROBOT_DIAMETER_M = 0.12
"""The PSDs measure rim to rim; the partner's centre is one body diameter farther."""
COMPASS_READS = 5
"""Compass readings averaged: the relative heading rests on them alone (framesync)."""
WINDOW_S = 4.0
"""How long a robot stands still, sending and listening, after its Hello: long enough for
a robot it calls to stop, face it and answer (about 2.5 s)."""
ANSWER_DEG = 45.0
ANSWER_RANGE_M = 0.10
"""A call is answered if the caller faces within ANSWER_DEG of the obstacle this robot
sees and its range agrees within ANSWER_RANGE_M: the obstacle is probably the caller."""
SEEN_LATERAL_M = 0.08
SEEN_RANGE_M = 0.08
"""A robot body the camera places this near the PSD's range, straight ahead, is the one in
front (clustering.bodies places bodies to 2 cm from 0.22 m on)."""
REPEATS = 2
FACING_TOLERANCE_DEG = 35.0
RANGE_TOLERANCE_M = 0.06


class Communicator(Behavior):
    name = "Communicator"

    def __init__(
        self,
        d: Devices,
        sir: SIR,
        cluster: ClusterPoint,
        status: Status,
        inbox: HelloInbox,
        rule: Rule,
    ) -> None:
        self.d, self.sir, self.cluster, self.status = d, sir, cluster, status
        self.inbox, self.rule = inbox, rule

    async def run(self) -> Result:
        d, sir = self.d, self.sir
        met_at = d.timer.now()
        await d.drive.stop()
        await self._keep_distance()
        still_since = d.timer.now()
        range_m = await self._face_nearest()
        if range_m is None:
            return self._abort("nothing near")
        seen = await self._robots_in_view()
        if not robot_ahead(seen, range_m):
            range_m, seen = await self._face_body(seen, range_m)
        if not robot_ahead(seen, range_m):
            where = ", ".join(f"({f:.2f}, {left:+.2f})" for f, left in seen)
            return self._abort(f"no robot in view at {range_m:.2f} m; bodies at [{where}]")
        own = Sighting(sir.pose, await self._compass())
        measured_at = d.timer.now()
        standing = Standing(
            d.robot_id, self.cluster.known, self.cluster.density, self.cluster.adopted_at
        )
        hello = Hello(
            d.robot_id,
            measured_at,
            own,
            range_m,
            standing,
            measured_at + WINDOW_S,
            still_since,
            self.cluster.radius,
        )
        for _ in range(REPEATS):
            d.radio.broadcast(hello.body())
            await d.timer.sleep(WINDOW_S / REPEATS)
        replies = [h for h in self.inbox.since(met_at - WINDOW_S) if h.sender != d.robot_id]
        if any(h.still_since > measured_at for h in replies):  # one stopped after we measured
            await sir.poll()
            assert sir.psd is not None
            range_m, measured_at = sir.psd.front + ROBOT_DIAMETER_M, d.timer.now()
        partner = partner_among(replies, own, range_m)
        if partner is None:
            return self._abort(why_no_partner(replies, own, range_m))
        if beats(standing, partner.standing, self.rule) or not partner.standing.known:
            self.status.note = f"kept point vs {partner.sender}"
            log.debug(
                "robot %d: kept its cluster point against robot %d", d.robot_id, partner.sender
            )
            return Result.DONE
        if not partner.still_since <= measured_at <= partner.still_until:
            return self._abort(f"robot {partner.sender} moved while measured")
        change = into_partner_frame(own, partner.sighting, range_m)
        await sir.poll()
        new = change.pose(sir.pose)
        await d.drive.set_position(new.x, new.y, new.theta_deg)
        s = partner.standing
        await self.cluster.adopt(d, sir, 0.0, 0.0, s.density, s.founded_at, partner.radius_m)
        self.status.density = s.density
        self.status.note = f"took point of {partner.sender}"
        log.debug("robot %d: took the cluster point of robot %d", d.robot_id, partner.sender)
        return Result.NEW_CLUSTER

    def _abort(self, why: str) -> Result:
        self.status.note = f"no partner: {why}"
        log.debug("robot %d: no meeting: %s", self.d.robot_id, why)
        return Result.GAVE_UP

    async def _keep_distance(self) -> None:
        """Back off from a touching obstacle, or close in on a far one, to about GAP_M:
        there the PSDs read true (thesis 2.1).  The centre stays put from then on."""
        d, sir = self.d, self.sir
        await sir.poll()
        assert sir.psd is not None
        if sir.psd.nearest < TOUCHING_M:
            await motion.straight(d, sir, -BACK_OFF_M, SPEED)
        elif GAP_M + 0.03 < sir.psd.front < PARTNER_MAX_M:
            await motion.straight(d, sir, sir.psd.front - GAP_M, SPEED, obstacle_m=GAP_M)

    async def _face_nearest(self) -> float | None:
        """Turn to the nearest obstacle round the front; the centre range to it, or None."""
        d, sir = self.d, self.sir
        nearest, towards = math.inf, 0.0
        here = 0.0
        for heading in SWEEP_DEG:
            await motion.turn(d, sir, heading - here)
            here = heading
            await sir.poll()
            assert sir.psd is not None
            for axis, reading in zip(
                PSD_AXES_DEG, (sir.psd.front, sir.psd.left, sir.psd.right), strict=True
            ):
                if reading < nearest:
                    nearest, towards = reading, heading + axis
        if nearest > PARTNER_MAX_M:
            return None
        await motion.turn(d, sir, towards - here)
        await sir.poll()
        assert sir.psd is not None
        return sir.psd.front + ROBOT_DIAMETER_M

    async def _face_body(
        self, seen: npt.NDArray[np.float64], range_m: float
    ) -> tuple[float, npt.NDArray[np.float64]]:
        """Turn to the nearest robot body in view, if one is near, and measure again.

        The PSD sweep faces the nearest obstacle to within 20 degrees, and a partner that
        moves meanwhile (it backs off, or closes in) is not there any more: the robot may
        face open floor or a wall while the camera shows the partner 0.2 m off and 25
        degrees aside (docs/communication.md)."""
        near = seen[np.hypot(seen[:, 0], seen[:, 1]) <= PARTNER_MAX_M + ROBOT_DIAMETER_M]
        if not len(near):
            return range_m, seen
        forward, left = near[np.argmin(np.hypot(near[:, 0], near[:, 1]))]
        await motion.turn(self.d, self.sir, math.degrees(math.atan2(left, forward)))
        await self.sir.poll()
        assert self.sir.psd is not None
        return self.sir.psd.front + ROBOT_DIAMETER_M, await self._robots_in_view()

    async def _robots_in_view(self) -> npt.NDArray[np.float64]:
        frame = await self.d.camera.frame()
        return bodies.robots_seen(frame.image, self.sir.tables, self.d.image_filter)

    async def _compass(self) -> float:
        return circular_mean_deg([await self.d.drive.compass() for _ in range(COMPASS_READS)])


def fits(own: Sighting, range_m: float, reply: Hello) -> bool:
    """Whether `reply` comes from the robot this one faces: it faces back (opposite compass
    headings) and sees this one at about the range this one sees it."""
    return (
        facing_each_other(own.compass_deg, reply.sighting.compass_deg, FACING_TOLERANCE_DEG)
        and abs(reply.range_m - range_m) <= RANGE_TOLERANCE_M
    )


def why_no_partner(replies: list[Hello], own: Sighting, range_m: float) -> str:
    """For the log: how many robots replied, and how far each misfit was from fitting."""
    latest = {h.sender: h for h in sorted(replies, key=lambda h: h.t_sent)}
    why = [f"{len(latest)} replies"]
    for h in latest.values():
        if not fits(own, range_m, h):
            off = facing_offset_deg(own.compass_deg, h.sighting.compass_deg)
            why.append(f"robot {h.sender} {off:+.0f} deg off facing, at {h.range_m:.2f} m")
    return f"{'; '.join(why)} (our range {range_m:.2f} m)"


def partner_among(replies: list[Hello], own: Sighting, range_m: float) -> Hello | None:
    """The single-reply rule of 6.2.4, applied to the replies that fit a meeting with the
    robot in front (`fits`).  In a crowd a third robot may meet one of the two at the same
    time, and its Hello, which fits no meeting with this robot, would otherwise abort
    theirs; several fitting replies still abort."""
    return identify_partner([h for h in replies if fits(own, range_m, h)])


def robot_ahead(seen: npt.NDArray[np.float64], range_m: float) -> bool:
    """Whether one of the robot bodies `seen` (forward, left) stands straight ahead at the
    centre range `range_m`, near enough to have been met (PARTNER_MAX_M).  Walls and cubes
    look the same as robots to the PSDs; a Hello sent for one of them misleads the robots
    that hear it, and with an unlimited radio range those are robots anywhere in the arena."""
    if range_m > PARTNER_MAX_M + ROBOT_DIAMETER_M:
        return False
    near = np.abs(seen[:, 0] - range_m) <= SEEN_RANGE_M
    return bool(np.any(near & (np.abs(seen[:, 1]) <= SEEN_LATERAL_M)))


def answers(call: Hello, compass_deg: float, bearing_deg: float, range_m: float) -> bool:
    """Whether the obstacle seen at `bearing_deg` off this robot's compass heading, at
    centre range `range_m`, is probably the robot that sent `call`: the caller faces it
    from the opposite direction (its own compass heading) at about the same range."""
    towards_caller = compass_deg + bearing_deg
    return (
        abs(facing_offset_deg(towards_caller, call.sighting.compass_deg)) <= ANSWER_DEG
        and abs(call.range_m - range_m) <= ANSWER_RANGE_M
    )


async def answer_call(inbox: HelloInbox, d: Devices, sir: SIR) -> bool:
    """Whether a robot calling now is probably the obstacle nearest this one's PSDs (see
    `answers`).  Reads the compass only when a call is open and an obstacle is near."""
    assert sir.psd is not None
    calls = [c for c in inbox.calls(d.timer.now()) if c.sender != d.robot_id]
    if not calls:
        return False
    readings = (sir.psd.front, sir.psd.left, sir.psd.right)
    reading, axis = min(zip(readings, PSD_AXES_DEG, strict=True))
    if reading > PARTNER_MAX_M:
        return False
    compass = await d.drive.compass()
    return any(answers(c, compass, axis, reading + ROBOT_DIAMETER_M) for c in calls)
