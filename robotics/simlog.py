"""Simulated time in a robot's log lines (`%(sim_t)s` in the format).

A log line stamped with wall-clock time alone cannot be matched to the simulation: in
lockstep a simulated second takes a few milliseconds or a few hundred, as the machine
allows.  `SimTime` gives every record the simulated time of the robot whose task logged
it, found through a context variable that `runtime.open_devices` sets and every task the
robot starts inherits; one process may run several robots (the tests do).  A record
logged outside a robot's tasks, on one of Zenoh's threads say, gets "-".
"""

from __future__ import annotations

import logging
from contextvars import ContextVar
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...


CURRENT: ContextVar[Clock | None] = ContextVar("swarm_robot_clock", default=None)


class SimTime(logging.Filter):
    """Sets `record.sim_t`: simulated seconds to a tenth, or "-"."""

    def filter(self, record: logging.LogRecord) -> bool:
        clock = CURRENT.get()
        record.sim_t = "-" if clock is None else f"{clock.now():.1f}"
        return True
