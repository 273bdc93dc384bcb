"""Telling a robot from a wall on the PSDs alone: a robot moves (thesis 6.2.4).

The thesis meets other robots by collision, because "another robot moves as well, and can
double the relative speed at which the robots approach each other".  The simulated PSDs
see robot bodies well, so robots here avoid each other before they touch; the same
observation, made before the contact, gives the meeting instead: while driving straight, an
obstacle whose front-PSD distance shrinks clearly faster than the robot advances is moving
towards it, and is probably a robot.  Walls, cubes and robots standing still close at the
robot's own speed and stay obstacles.  The rate is the least-squares slope of distance over
distance driven, so that PSD noise averages out; a sudden drop (another object entering
the beam) starts the track afresh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from clustering.framesync import wrap_deg
from clustering.sir import Pose2

WATCH_M = 0.50
"""Obstacles are followed from this distance on (the PSDs read well enough there)."""
MIN_DRIVEN_M = 0.08
"""The robot must have advanced this far for the rate to stand out from PSD noise."""
CLOSING_RATIO = 1.5
"""Closing this much faster than driving: the obstacle comes towards us (head-on: 2)."""
JUMP_M = 0.10
"""A drop this large between two readings is a new object in the beam, not motion."""
STRAIGHT_DEG = 5.0


def closing_rate(track: list[tuple[float, float]]) -> float:
    """Least-squares slope of -distance over distance driven (1 for a wall)."""
    n = len(track)
    mx = sum(x for x, _ in track) / n
    my = sum(y for _, y in track) / n
    sxx = sum((x - mx) ** 2 for x, _ in track)
    sxy = sum((x - mx) * (y - my) for x, y in track)
    return -sxy / sxx if sxx > 0 else 0.0


@dataclass
class ClosingWatch:
    start: Pose2 | None = None
    track: list[tuple[float, float]] = field(default_factory=list)
    """(distance driven since `start`, front PSD reading)."""

    def reset(self) -> None:
        self.start = None
        self.track = []

    def robot_ahead(self, pose: Pose2, front_m: float) -> bool:
        """Feed one reading while driving forward; True when the obstacle ahead moves."""
        s = self.start
        jumped = bool(self.track) and self.track[-1][1] - front_m > JUMP_M
        turned = s is not None and abs(wrap_deg(pose.theta_deg - s.theta_deg)) > STRAIGHT_DEG
        if front_m >= WATCH_M or jumped or turned:
            self.reset()
        if front_m >= WATCH_M:
            return False
        if self.start is None:
            self.start = pose
        self.track.append((self.start.distance(pose.x, pose.y), front_m))
        driven = self.track[-1][0] - self.track[0][0]
        return driven >= MIN_DRIVEN_M and closing_rate(self.track) > CLOSING_RATIO
