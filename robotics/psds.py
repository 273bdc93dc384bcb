"""PSDs (thesis 5.3): the three infra-red distances, front, front-left and front-right."""

from __future__ import annotations

import math
from dataclasses import dataclass

from robotics.drive import DriveState
from robotics.link import WorldLink


@dataclass(frozen=True)
class PsdReading:
    front: float
    left: float
    right: float
    t: float

    @property
    def nearest(self) -> float:
        return min(self.front, self.left, self.right)


class PSDs:
    def __init__(self, link: WorldLink) -> None:
        self.link = link

    async def read(self) -> PsdReading:
        """Distances in metres; a free sensor reads its maximum range."""
        d = (await self.link.request(self.link.keys.sensor(self.link.robot_id, "psd"))).data
        return PsdReading(d["front"], d["left"], d["right"], d["t"])

    async def read_with_drive(self) -> tuple[PsdReading, DriveState]:
        """The PSDs and the drive state in one round trip, as SIR polls both every cycle."""
        d = (await self.link.request(self.link.keys.sensor(self.link.robot_id, "state"))).data
        p = d["psd"]
        x, y, th = d["pose"]
        drive = DriveState(d["t"], d["done"], d["remaining"], d["stalled"], x, y, math.degrees(th))
        return PsdReading(p["front"], p["left"], p["right"], d["t"]), drive
