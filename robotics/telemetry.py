"""Telemetry: what a robot tells observers about its mind (active behaviour, cluster point,
what SIR saw), so a viewer can draw it.  Ground truth cannot show beliefs; only the robot
knows them.

It publishes `robot/<id>/status` at most `MAX_RATE_HZ` times a wall second, whatever the
simulated speed, and repeats an unchanged status every `REPEAT_S` for observers that join
late.  Publishing never waits: a change that comes too soon after the last put is sent by
a loop timer (`call_later`, no task) when the interval has passed.  Nothing in the swarm
reads this key; it is output only, like the LCD.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from robotics.timer import Timer
from world.protocol import Keys, dumps

MAX_RATE_HZ = 2.0
REPEAT_S = 2.0
MAX_DETECTIONS = 8
"""Detections kept from one frame: the payload stays far below the 4096 B observers accept."""
NAME_CHARS = 32


@dataclass(frozen=True)
class Detection:
    """A cube seen in one camera frame, in image coordinates (row 0 at the top)."""

    row: int
    """Image row of the cube's lowest visible pixels."""
    start: int
    """First image column of the run."""
    end: int
    """Last image column of the run (inclusive)."""

    def as_list(self) -> list[int]:
        return [self.row, self.start, self.end]


class Telemetry:
    """The robot's status publisher; behaviours report to it, it decides when to put."""

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: int, timer: Timer) -> None:
        self.session, self.keys, self.id, self.timer = session, keys, robot_id, timer
        self.behavior: str | None = None
        self.cluster_point: tuple[float, float] | None = None
        self.frame_t: float | None = None
        self.detections: tuple[Detection, ...] = ()
        self._last = -1e9
        self._handle: asyncio.TimerHandle | None = None
        self._closed = False

    # reports ---------------------------------------------------------------------------------
    def set_behavior(self, name: str | None) -> None:
        """The behaviour now running (None: the Commander is not running)."""
        self.behavior = None if name is None else name[:NAME_CHARS]
        self._changed()

    def set_cluster_point(self, point: tuple[float, float] | None) -> None:
        """The believed cluster point in the robot's own (odometry) frame, or None."""
        self.cluster_point = None if point is None else (float(point[0]), float(point[1]))
        self._changed()

    def set_detections(self, frame_t: float, detections: list[Detection]) -> None:
        """SIR's result for the camera frame taken at simulated time `frame_t`."""
        self.frame_t = frame_t
        self.detections = tuple(detections[:MAX_DETECTIONS])
        self._changed()

    def clear(self) -> None:
        """The clustering stopped: no behaviour, and its cluster point is forgotten."""
        self.behavior, self.cluster_point = None, None
        self._changed()

    # publishing ------------------------------------------------------------------------------
    def message(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "t": self.timer.now(),
            "behavior": self.behavior,
            "cluster_point": None if self.cluster_point is None else list(self.cluster_point),
            "frame_t": self.frame_t,
            "detections": [d.as_list() for d in self.detections],
        }

    def _changed(self) -> None:
        if self._closed:
            return
        wait = self._last + 1.0 / MAX_RATE_HZ - time.monotonic()
        if wait <= 0:
            self.publish()
        else:
            self._schedule(wait)

    def _schedule(self, delay: float) -> None:
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:  # no loop (a test calling from outside): the next change sends it
            return
        if self._handle is not None and not self._handle.cancelled():
            if self._handle.when() <= loop.time() + delay:
                return  # a put is already due soon enough
            self._handle.cancel()
        self._handle = loop.call_later(delay, self.publish)

    def publish(self) -> None:
        """Put the status now, and arrange the repeat of an unchanged one."""
        if self._closed:
            return
        if self._handle is not None:
            self._handle.cancel()
        self._last = time.monotonic()
        with contextlib.suppress(zenoh.ZError):
            self.session.put(self.keys.status(self.id), dumps(self.message()))
        with contextlib.suppress(RuntimeError):  # no running loop: no repeats
            self._handle = asyncio.get_running_loop().call_later(REPEAT_S, self.publish)

    def close(self) -> None:
        self._closed = True
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None
