"""Keyboard (thesis 5.3): the four EyeBot keys, pressed from outside over Zenoh.

A press arrives on `robot/<id>/key` (this robot) or `robots/key` (all robots) as
{"key": 1..4}.  Presses queue in order; anything else is dropped and counted.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

import zenoh

from world.errors import PayloadError
from world.guard import Rejections
from world.net import to_loop
from world.protocol import Keys, get_int, loads

log = logging.getLogger("swarm.robot")
KEYS = (1, 2, 3, 4)
QUEUE_LIMIT = 32


class Keyboard:
    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: int) -> None:
        self.session, self.keys, self.id = session, keys, robot_id
        self.rejections = Rejections(log)
        self._queue: asyncio.Queue[int] = asyncio.Queue(QUEUE_LIMIT)
        self._declared: list[Any] = []

    def declare(self) -> None:
        loop = asyncio.get_running_loop()
        self._declared = [
            self.session.declare_subscriber(self.keys.key(self.id), to_loop(loop, self._on_key)),
            self.session.declare_subscriber(self.keys.key_all, to_loop(loop, self._on_key)),
        ]

    def close(self) -> None:
        for entity in self._declared:
            entity.undeclare()
        self._declared.clear()

    def _on_key(self, sample: zenoh.Sample) -> None:
        try:
            key = get_int(loads(sample.payload.to_bytes(), 256), "key", lo=1, hi=4)
        except PayloadError as exc:
            self.rejections.reject("key", str(exc))
            return
        if self._queue.full():
            self.rejections.reject("key", "key queue full")
            return
        self._queue.put_nowait(key)

    async def wait_key(self) -> int:
        """The next key pressed (waits on input, so it never holds up lockstep)."""
        return await self._queue.get()

    def press(self, key: int) -> None:
        """Press a key locally (as the robot's own buttons would)."""
        if key not in KEYS:
            raise ValueError(f"EyeBot keys are {KEYS}, not {key}")
        self._queue.put_nowait(key)
