"""Communicator (thesis 4.6, 5.3, 6.2.4): after a collision, agree on one cluster point.

Only robots collide unseen (walls show on the PSDs in time), so a robot that stalls
probably hit another robot; so does one that sees an obstacle come towards it
(clustering.closing).  It backs off out of the PSDs' blind range or closes in to where
they are accurate, turns to face the nearest obstacle, measures the range and broadcasts a Hello (its pose, compass heading,
range and cluster point), repeated once against loss, and listens meanwhile.  Exactly one
robot answering identifies the partner; none or several abort.  So do answers that do not
fit a meeting: a partner must face us (opposite compass headings) at the range we see.
The rule (denser, or older) picks the winner; both robots apply it to the same two
standings, so only the loser acts: it re-bases its frame onto the winner's (framesync), and
from then on both push to the same point.  Neither waits for the other's consent, so a
lost message costs a missed meeting, never two robots holding each other's old points.
"""

from __future__ import annotations

import logging
import math

from clustering import motion
from clustering.behavior import Behavior, Result, Status
from clustering.cluster import ClusterPoint
from clustering.framesync import Sighting, circular_mean_deg, facing_each_other, into_partner_frame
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
WINDOW_S = 2.0
"""How long a robot stands still, sending and listening, after its Hello."""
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
        partner = identify_partner(replies)
        if partner is None:
            return self._abort(f"{len({h.sender for h in replies})} replies")
        if not self._fits(own, range_m, partner):
            return self._abort(f"robot {partner.sender} is not the one in front")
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

    def _fits(self, own: Sighting, range_m: float, partner: Hello) -> bool:
        return (
            facing_each_other(own.compass_deg, partner.sighting.compass_deg, FACING_TOLERANCE_DEG)
            and abs(partner.range_m - range_m) <= RANGE_TOLERANCE_M
        )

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

    async def _compass(self) -> float:
        return circular_mean_deg([await self.d.drive.compass() for _ in range(COMPASS_READS)])
