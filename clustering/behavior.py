"""Behavior base class and result codes (thesis 5.2, 5.3).

A behaviour is a full control program that runs until it has served its purpose or
cannot cope, and then returns a result code; the Commander picks the next behaviour
from that code.  A behaviour is never pre-empted (5.2).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass


class Result(enum.Enum):
    CUBE_FOUND = "cube found"
    ROBOT_FOUND = "robot found"
    STALLED = "stalled"
    OBSTACLE = "obstacle"
    DONE = "done"
    CUBE_LOST = "cube lost"
    GAVE_UP = "gave up"
    NEW_CLUSTER = "new cluster point"


@dataclass
class Status:
    """What the UI shows on the LCD: written by the behaviours, read by the UI task."""

    robot_id: int
    strategy: str
    state: str = "stopped"
    behavior: str = "-"
    cubes_pushed: int = 0
    density: float = 0.0
    note: str = ""


class Behavior(ABC):
    """One behaviour; subclasses get the devices they need in their constructor."""

    name: str = "behavior"

    @abstractmethod
    async def run(self) -> Result:
        """Control the robot until this behaviour is done; return why it ended."""
