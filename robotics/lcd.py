"""LCD (thesis 5.3): the text lines a robot shows, published for observers and swarm-ctl."""

from __future__ import annotations

import time

import zenoh

from robotics.timer import Timer
from world.protocol import Keys, dumps

LINES = 7
COLUMNS = 32
MIN_INTERVAL_S = 0.1
"""Publish at most ten times a wall second, however fast simulated time runs."""
REPEAT_S = 1.0
"""Unchanged text is published again each wall second, for observers that join late."""


class LCD:
    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: int, timer: Timer) -> None:
        self.session, self.keys, self.id, self.timer = session, keys, robot_id, timer
        self.lines = [""] * LINES
        self._published: list[str] | None = None
        self._last = 0.0

    def write(self, line: int, text: str) -> None:
        """Show `text` on `line` (0-based), cut to the display width."""
        if not 0 <= line < LINES:
            raise ValueError(f"the LCD has lines 0..{LINES - 1}, not {line}")
        self.lines[line] = text[:COLUMNS]
        self.flush()

    def show(self, lines: list[str]) -> None:
        self.lines = [text[:COLUMNS] for text in (lines + [""] * LINES)[:LINES]]
        self.flush()

    def flush(self, force: bool = False) -> None:
        now = time.monotonic()
        stale = now - self._last >= REPEAT_S
        if not force and (
            now - self._last < MIN_INTERVAL_S or (self.lines == self._published and not stale)
        ):
            return
        self._published, self._last = list(self.lines), now
        self.session.put(
            self.keys.lcd(self.id),
            dumps({"id": self.id, "t": self.timer.now(), "lines": self.lines}),
        )
