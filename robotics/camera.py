"""Camera (thesis 5.3): the latest 80x60 RGB frame and the simulated time it was taken."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robotics.link import WorldLink


@dataclass(frozen=True)
class Frame:
    image: np.ndarray
    """(60, 80, 3) uint8 RGB, row 0 at the top."""
    t: float


class Camera:
    def __init__(self, link: WorldLink) -> None:
        self.link = link

    async def frame(self) -> Frame:
        reply = await self.link.request(self.link.keys.sensor(self.link.robot_id, "camera"))
        h, w, c = reply.data["shape"]
        image = np.frombuffer(reply.raw, np.uint8).reshape(h, w, c)
        return Frame(image, float(reply.data["t"]))
