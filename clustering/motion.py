"""Monitored motion primitives shared by the behaviours: every move watches PSDs and stall."""

from __future__ import annotations

import enum

from clustering.sir import SIR
from robotics.runtime import Devices

TURN_SPEED_DEG = 90.0
SEGMENT_TIMEOUT_S = 20.0


class Outcome(enum.Enum):
    DONE = "done"
    OBSTACLE = "obstacle"
    STALLED = "stalled"


async def turn(
    d: Devices, sir: SIR, angle_deg: float, speed_deg: float = TURN_SPEED_DEG
) -> Outcome:
    """Turn on the spot; only a stall ends it early."""
    if abs(angle_deg) < 0.5:
        return Outcome.DONE
    await d.drive.turn(angle_deg, speed_deg)
    return await _follow(d, sir, None)


async def straight(
    d: Devices, sir: SIR, distance: float, speed: float, obstacle_m: float | None = None
) -> Outcome:
    """Drive straight; moving forward, an obstacle nearer than `obstacle_m` stops it.
    Backing up goes only as far as no cube seen lately is behind (`SIR.room_behind`)."""
    if distance < 0:
        distance = -sir.room_behind(-distance)
    if abs(distance) < 0.005:
        return Outcome.DONE
    await d.drive.straight(distance, speed)
    return await _follow(d, sir, obstacle_m if distance > 0 else None)


async def curve(
    d: Devices,
    sir: SIR,
    distance: float,
    angle_deg: float,
    speed: float,
    obstacle_m: float | None = None,
    side_obstacle_m: float | None = None,
) -> Outcome:
    """Drive an arc; an obstacle nearer than `obstacle_m` ahead, or `side_obstacle_m` on a
    front-side PSD, stops it."""
    await d.drive.curve(distance, angle_deg, speed)
    return await _follow(d, sir, obstacle_m, side_obstacle_m)


async def _follow(
    d: Devices, sir: SIR, obstacle_m: float | None, side_obstacle_m: float | None = None
) -> Outcome:
    deadline = d.timer.now() + SEGMENT_TIMEOUT_S
    sir.stall_count = 0
    while True:
        await sir.fresh()
        assert sir.drive is not None and sir.psd is not None
        if sir.stalled:
            await d.drive.stop()
            return Outcome.STALLED
        if (obstacle_m is not None and sir.psd.front < obstacle_m) or (
            side_obstacle_m is not None and min(sir.psd.left, sir.psd.right) < side_obstacle_m
        ):
            await d.drive.stop()
            return Outcome.OBSTACLE
        if sir.drive.done:
            return Outcome.DONE
        if d.timer.now() > deadline:
            await d.drive.stop()
            return Outcome.STALLED
