"""Camera (thesis 5.3): the latest 80x60 RGB frame and the simulated time it was taken."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from robotics.link import Reply, WorldLink
from world.errors import PayloadError
from world.protocol import get_float, get_int

log = logging.getLogger("swarm.robot")


@dataclass(frozen=True)
class Frame:
    image: np.ndarray
    """(60, 80, 3) uint8 RGB, row 0 at the top."""
    t: float


class Camera:
    def __init__(self, link: WorldLink) -> None:
        self.link = link

    def want(self, at: float) -> None:
        """Ask for a frame with the tick of the first lockstep round at or after simulated
        time `at` (docs/protocol.md, Tick): `frame` then takes it without a round trip."""
        self.link.frame_at = at if self.link.frame_at is None else min(at, self.link.frame_at)

    async def frame(self) -> Frame:
        """This round's frame if it came with the tick, else one the world renders now."""
        sent = self.link.tick_frame()
        if sent is not None:
            try:
                return _decode(sent)
            except PayloadError as exc:
                log.warning("robot %d: bad frame in a tick: %s", self.link.robot_id, exc)
        return _decode(await self.link.request(self.link.keys.sensor(self.link.robot_id, "camera")))


def _decode(reply: Reply) -> Frame:
    shape = reply.data.get("shape")
    if not isinstance(shape, list) or len(shape) != 3:
        raise PayloadError("a camera frame needs 'shape': [rows, cols, 3]")
    h, w, c = (get_int({"n": n}, "n", lo=1, hi=4096) for n in shape)
    if h * w * c != len(reply.raw) or c != 3:
        raise PayloadError(f"a camera frame of shape {shape} cannot hold {len(reply.raw)} bytes")
    t = get_float(reply.data, "t", lo=0.0, hi=1e12)
    return Frame(np.frombuffer(reply.raw, np.uint8).reshape(h, w, c), t)
