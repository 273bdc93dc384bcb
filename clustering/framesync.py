"""Frame synchronisation of two robots that face each other (thesis 6.2.4, 6.1.1).

Each robot dead-reckons in its own global frame, whose origin is its cluster point.  When
robot L (the loser of the comparison) and robot W (the winner) have met, L re-bases its
frame onto W's, so that W's cluster point, W's origin, becomes L's too.  What L knows:

- its own pose (xL, yL, thL) in its own frame, and W's pose (xW, yW, thW) in W's frame,
  which W sent by radio;
- the compass headings cL and cW of both robots (world-fixed, so comparable);
- where W's centre is from L: range rho and bearing beta in L's local frame (x forward,
  y left), measured with the front PSD after L has turned to face W.

Geometry.  A frame's orientation in the world is compass heading minus own-frame heading.
A direction a in L's frame is a + (cL - thL) in the world and so a + (cL - thL) - (cW - thW)
in W's frame: the rotation that takes L-frame directions to W-frame directions is

    phi = (cL - thL) - (cW - thW).

In W's frame L's heading is thL + phi, and W's centre lies rho away from L along
thL + phi + beta.  Hence L's position in W's frame is

    pL' = pW - rho * (cos(thL + phi + beta), sin(thL + phi + beta)),

and any point p of L's frame maps to R(phi) (p - pL) + pL' in W's frame.  Only the two
compasses carry the relative heading; the robots' own headings, PSD range and bearing
and W's position carry the rest.  Errors: a compass error of e radians turns the
re-based frame by e, which misplaces the cluster point by about e times L's distance
from it (2 degrees at 1 m: 3.5 cm); a bearing error of b misplaces it by about rho * b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from clustering.sir import Pose2


def wrap_deg(angle: float) -> float:
    """An angle in degrees wrapped to [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


def circular_mean_deg(angles: list[float]) -> float:
    """Mean of compass readings, right across the +-180 degree seam."""
    s = sum(math.sin(math.radians(a)) for a in angles)
    c = sum(math.cos(math.radians(a)) for a in angles)
    return math.degrees(math.atan2(s, c))


@dataclass(frozen=True)
class Sighting:
    """One robot's view of a meeting: its pose in its own frame and its compass heading."""

    pose: Pose2
    compass_deg: float


@dataclass(frozen=True)
class FrameChange:
    """A rigid map from one robot's frame to another's: rotate by `turn_deg` about
    `pivot` (given in the old frame), then put the pivot at `pivot_new`."""

    turn_deg: float
    pivot: tuple[float, float]
    pivot_new: tuple[float, float]

    def point(self, x: float, y: float) -> tuple[float, float]:
        th = math.radians(self.turn_deg)
        dx, dy = x - self.pivot[0], y - self.pivot[1]
        return (
            self.pivot_new[0] + math.cos(th) * dx - math.sin(th) * dy,
            self.pivot_new[1] + math.sin(th) * dx + math.cos(th) * dy,
        )

    def pose(self, pose: Pose2) -> Pose2:
        x, y = self.point(pose.x, pose.y)
        return Pose2(x, y, wrap_deg(pose.theta_deg + self.turn_deg))


def into_partner_frame(
    own: Sighting, partner: Sighting, range_m: float, bearing_deg: float = 0.0
) -> FrameChange:
    """The map from the own frame into the partner's, given where the partner is seen
    (`range_m` centre to centre, `bearing_deg` in the own local frame); module docstring."""
    phi = wrap_deg(
        (own.compass_deg - own.pose.theta_deg) - (partner.compass_deg - partner.pose.theta_deg)
    )
    towards = math.radians(own.pose.theta_deg + phi + bearing_deg)
    here = (
        partner.pose.x - range_m * math.cos(towards),
        partner.pose.y - range_m * math.sin(towards),
    )
    return FrameChange(phi, (own.pose.x, own.pose.y), here)


def facing_each_other(
    own_compass_deg: float, partner_compass_deg: float, tolerance_deg: float
) -> bool:
    """Two robots that have both turned to face the other head in opposite directions."""
    return abs(facing_offset_deg(own_compass_deg, partner_compass_deg)) <= tolerance_deg


def facing_offset_deg(own_compass_deg: float, partner_compass_deg: float) -> float:
    """How far two compass headings are from opposite, in (-180, 180] degrees."""
    return wrap_deg(partner_compass_deg - own_compass_deg - 180.0)
