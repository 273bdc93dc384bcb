"""The closing watch (clustering.closing): a wall closes at the robot's speed, a robot faster."""

from __future__ import annotations

import numpy as np

from clustering.closing import ClosingWatch
from clustering.sir import Pose2

STEP_M = 0.02
"""Explorer cruise (0.2 m/s) over one SIR reading (0.1 s)."""
PSD_SIGMA_M = 0.004 + 0.02 * 0.4
"""The world's PSD noise at 40 cm (world.model.NoiseModel)."""


def approach(
    watch: ClosingWatch, rng: np.random.Generator, start_m: float, other_speed: float
) -> bool:
    """Drive at the obstacle until 15 cm (the Explorer turns away there); any alarm?"""
    gap, x = start_m, 0.0
    while gap > 0.15:
        if watch.robot_ahead(Pose2(x, 0.0, 0.0), gap + float(rng.normal(0, PSD_SIGMA_M))):
            return True
        x += STEP_M
        gap -= STEP_M * (1 + other_speed)
    return False


def test_walls_and_standing_robots_are_obstacles() -> None:
    rng = np.random.default_rng(1)
    alarms = sum(approach(ClosingWatch(), rng, 0.6, 0.0) for _ in range(500))
    assert alarms <= 5  # at most 1 % false meetings (none measured in 2000)


def test_a_robot_coming_head_on_is_a_meeting() -> None:
    rng = np.random.default_rng(2)
    assert sum(approach(ClosingWatch(), rng, 0.6, 1.0) for _ in range(200)) >= 190


def test_an_object_entering_the_beam_is_no_motion() -> None:
    watch = ClosingWatch()
    for i in range(5):
        assert not watch.robot_ahead(Pose2(i * STEP_M, 0.0, 0.0), 0.45 - i * STEP_M)
    # A cube slides into the beam: one big drop, then the robot's own speed again.
    for i in range(5, 12):
        assert not watch.robot_ahead(Pose2(i * STEP_M, 0.0, 0.0), 0.30 - (i - 5) * STEP_M)


def test_turning_starts_the_track_afresh() -> None:
    watch = ClosingWatch()
    watch.robot_ahead(Pose2(0.0, 0.0, 0.0), 0.45)
    assert watch.start is not None
    watch.robot_ahead(Pose2(0.02, 0.0, 30.0), 0.30)
    assert watch.start == Pose2(0.02, 0.0, 30.0) and len(watch.track) == 1
