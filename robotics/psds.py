"""PSDs (thesis 5.3): the three infra-red distances, front, front-left and front-right."""

from __future__ import annotations

from dataclasses import dataclass

from robotics.drive import DriveState
from robotics.link import WorldLink
from robotics.sensed import Sensed, parse_sensed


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
        return (await self.read_with_drive())[0]

    async def read_with_drive(self) -> tuple[PsdReading, DriveState]:
        """The PSDs and the drive state together, as SIR polls both every cycle: this
        lockstep round's reading, else one round trip to the world."""
        sensed = self.link.sensed() or await self._query()
        front, left, right = sensed.psd
        return PsdReading(front, left, right, sensed.t), DriveState.of(sensed.drive)

    async def _query(self) -> Sensed:
        reply = await self.link.request(self.link.keys.sensor(self.link.robot_id, "state"))
        return parse_sensed(reply.data)
