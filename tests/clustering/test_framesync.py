"""Frame synchronisation (clustering.framesync, thesis 6.2.4) on random meetings.

Each robot's own frame is a random rigid placement in the world, its pose in that frame
follows from its true pose, and the partner is seen at the true range and bearing.  After
re-basing, the loser's origin must lie where the winner's does: within 1e-9 m without
noise, and within 0.10 m in 95 % of meetings with the robots' sensor noise (compass 2
degrees averaged over five readings, PSD range 5 mm, bearing 5 degrees).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from clustering.framesync import (
    Sighting,
    circular_mean_deg,
    facing_each_other,
    into_partner_frame,
    wrap_deg,
)
from clustering.sir import Pose2

NOISELESS_TOLERANCE_M = 1e-9
NOISY_TOLERANCE_M = 0.10
"""Cluster point mismatch allowed in 95 % of noisy meetings."""


def world_of(frame: Pose2, x: float, y: float) -> tuple[float, float]:
    """Where a point of a frame lies in the world; `frame` is the frame's origin pose there."""
    return frame.to_global(x, y)


def in_frame(frame: Pose2, world: Pose2) -> Pose2:
    """A true world pose as a robot with that frame dead-reckons it."""
    x, y = frame.to_local(world.x, world.y)
    return Pose2(x, y, wrap_deg(world.theta_deg - frame.theta_deg))


def frame_from_pose(world: Pose2, own: Pose2) -> Pose2:
    """The frame in which a robot at true pose `world` believes it is at `own`."""
    th = wrap_deg(world.theta_deg - own.theta_deg)
    r = math.radians(th)
    return Pose2(
        world.x - (math.cos(r) * own.x - math.sin(r) * own.y),
        world.y - (math.sin(r) * own.x + math.cos(r) * own.y),
        th,
    )


def random_meeting(
    rng: np.random.Generator,
) -> tuple[Pose2, Pose2, Pose2, Pose2, float, float]:
    """(loser's true pose, winner's true pose, their frames, true range, true bearing)."""
    loser = Pose2(*rng.uniform(0.2, 1.8, 2), float(rng.uniform(-180, 180)))
    rho = float(rng.uniform(0.14, 0.30))
    beta = float(rng.uniform(-30, 30))
    wx, wy = loser.to_global(rho * math.cos(math.radians(beta)), rho * math.sin(math.radians(beta)))
    winner = Pose2(wx, wy, float(rng.uniform(-180, 180)))
    frames = [Pose2(*rng.uniform(-1.0, 3.0, 2), float(rng.uniform(-180, 180))) for _ in range(2)]
    return loser, winner, frames[0], frames[1], rho, beta


def mismatch(
    rng: np.random.Generator,
    compass_sigma: float = 0.0,
    range_sigma: float = 0.0,
    bearing_sigma: float = 0.0,
) -> float:
    loser, winner, loser_frame, winner_frame, rho, beta = random_meeting(rng)

    def compass(true_deg: float) -> float:
        return circular_mean_deg([true_deg + float(rng.normal(0, compass_sigma)) for _ in range(5)])

    own = Sighting(in_frame(loser_frame, loser), compass(loser.theta_deg))
    partner = Sighting(in_frame(winner_frame, winner), compass(winner.theta_deg))
    change = into_partner_frame(
        own,
        partner,
        rho + float(rng.normal(0, range_sigma)),
        beta + float(rng.normal(0, bearing_sigma)),
    )
    rebased = change.pose(own.pose)
    new_frame = frame_from_pose(loser, rebased)
    # Both cluster points are their frames' origins.
    lx, ly = world_of(new_frame, 0.0, 0.0)
    wx, wy = world_of(winner_frame, 0.0, 0.0)
    return math.hypot(lx - wx, ly - wy)


def test_noiseless_meetings_give_the_same_cluster_point() -> None:
    rng = np.random.default_rng(11)
    worst = max(mismatch(rng) for _ in range(500))
    assert worst < NOISELESS_TOLERANCE_M


def test_noisy_meetings_stay_within_the_stated_tolerance() -> None:
    rng = np.random.default_rng(12)
    errors = [
        mismatch(rng, compass_sigma=2.0, range_sigma=0.005, bearing_sigma=5.0) for _ in range(500)
    ]
    assert float(np.percentile(errors, 95)) < NOISY_TOLERANCE_M


def test_rebasing_keeps_distances_and_turns_headings() -> None:
    rng = np.random.default_rng(13)
    loser, winner, loser_frame, winner_frame, rho, _ = random_meeting(rng)
    own = Sighting(in_frame(loser_frame, loser), loser.theta_deg)
    partner = Sighting(in_frame(winner_frame, winner), winner.theta_deg)
    change = into_partner_frame(own, partner, rho)
    a, b = (0.3, -0.2), (1.1, 0.7)
    pa, pb = change.point(*a), change.point(*b)
    assert math.dist(pa, pb) == pytest.approx(math.dist(a, b), abs=1e-12)
    turned = change.pose(Pose2(0.0, 0.0, 10.0)).theta_deg
    assert wrap_deg(turned - 10.0 - change.turn_deg) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "a, b, facing",
    [
        (0.0, 180.0, True),
        (170.0, -15.0, True),
        (90.0, -60.0, True),
        (0.0, 90.0, False),
        (10.0, 10.0, False),
    ],
)
def test_facing_each_other(a: float, b: float, facing: bool) -> None:
    assert facing_each_other(a, b, 35.0) is facing


def test_compass_mean_crosses_the_seam() -> None:
    assert wrap_deg(circular_mean_deg([179.0, -179.0]) - 180.0) == pytest.approx(0.0, abs=1e-9)
    assert circular_mean_deg([10.0, 20.0]) == pytest.approx(15.0)
