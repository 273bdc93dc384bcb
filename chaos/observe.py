"""The harness as an observer: it reads the world's events, metrics and truth, and the
liveliness tokens, to time when the rest of the system noticed a fault and recovered.

Robots never read these streams (DESIGN rule 1); a viewer or a recorder could do the
same.  Zenoh callbacks only hand samples to the loop, and every wait is on a condition
re-checked when something arrives, bounded by a wall-clock timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from world.net import to_loop
from world.protocol import Keys

TruthSink = Callable[[dict[str, Any], float], None]
MAX_OBSERVED_BYTES = 4 << 20


@dataclass(frozen=True)
class Event:
    """A world event; `wall` is the world's own stamp (same machine, same clock)."""

    name: str
    wall: float
    t: float
    robot: int | None
    detail: dict[str, Any]


@dataclass
class Observer:
    session: zenoh.Session
    keys: Keys
    on_truth: TruthSink | None = None
    on_world_started: Callable[[], None] | None = None
    events: list[Event] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    metrics_wall: float = 0.0
    truth: dict[str, Any] = field(default_factory=dict)
    first_truth: dict[str, Any] = field(default_factory=dict)
    world_token: list[tuple[float, bool]] = field(default_factory=list)
    """(wall, present) for every change of the world's liveliness token."""
    clustered_at: float | None = None
    """Simulated time of the first metrics message with all cubes in one cluster."""
    rejected: int = 0
    _last_pause: Event | None = None
    _changed: asyncio.Event = field(default_factory=asyncio.Event)
    _declared: list[Any] = field(default_factory=list)

    def declare(self) -> None:
        loop = asyncio.get_running_loop()
        s, k = self.session, self.keys
        self._declared = [
            s.declare_subscriber(k.events, to_loop(loop, self._on_event)),
            s.declare_subscriber(k.metrics, to_loop(loop, self._on_metrics)),
            s.declare_subscriber(k.truth, to_loop(loop, self._on_truth)),
            s.liveliness().declare_subscriber(
                k.world_alive, to_loop(loop, self._on_world_token), history=True
            ),
        ]

    def close(self) -> None:
        for entity in self._declared:
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        self._declared.clear()

    # input ------------------------------------------------------------------------------------
    def _decode(self, sample: zenoh.Sample) -> dict[str, Any] | None:
        raw = sample.payload.to_bytes()
        try:
            msg = json.loads(raw) if len(raw) <= MAX_OBSERVED_BYTES else None
        except (UnicodeDecodeError, json.JSONDecodeError):
            msg = None
        if not isinstance(msg, dict):
            self.rejected += 1
            return None
        return msg

    def _on_event(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None or not isinstance(msg.get("event"), str):
            return
        rid = msg.get("id")
        detail = msg.get("detail")
        wall = msg.get("wall")
        self.events.append(
            Event(
                msg["event"],
                float(wall) if isinstance(wall, int | float) else time.time(),
                float(msg.get("t", 0.0)),
                rid if isinstance(rid, int) else None,
                detail if isinstance(detail, dict) else {},
            )
        )
        if msg["event"] == "paused_at":
            self._last_pause = self.events[-1]
        if msg["event"] == "world_started" and self.on_world_started is not None:
            self.on_world_started()
        self._changed.set()

    def _on_metrics(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None or not isinstance(msg.get("t"), int | float):
            return
        self.metrics, self.metrics_wall = msg, time.time()
        if msg.get("single_cluster") and self.clustered_at is None:
            self.clustered_at = float(msg["t"])
        self._changed.set()

    def _on_truth(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None or not isinstance(msg.get("robots"), list):
            return
        if not self.first_truth:
            self.first_truth = msg
        self.truth = msg
        if self.on_truth is not None:
            self.on_truth(msg, time.time())
        self._changed.set()

    def _on_world_token(self, sample: zenoh.Sample) -> None:
        self.world_token.append((time.time(), sample.kind == zenoh.SampleKind.PUT))
        self._changed.set()

    # queries ----------------------------------------------------------------------------------
    @property
    def sim_t(self) -> float:
        """The world's latest simulated time: from metrics, or where it paused since."""
        t = float(self.metrics.get("t", 0.0))
        paused = self.paused_at(self.metrics_wall)
        return paused.t if paused is not None else t

    def paused_at(self, since: float) -> Event | None:
        """The latest `paused_at` event (the clock held at a time it was asked to stop at)
        stamped at or after `since`."""
        last = self._last_pause
        return last if last is not None and last.wall >= since else None

    def world_up(self) -> bool:
        return bool(self.world_token) and self.world_token[-1][1]

    def world_gone_since(self, wall: float) -> float | None:
        """When the world's token went after `wall`, as every robot sees it."""
        return next((w for w, up in self.world_token if w >= wall and not up), None)

    def event(self, names: tuple[str, ...], robot: int | None, since: float) -> Event | None:
        """The first event of one of `names` about `robot` stamped at or after `since`."""
        for ev in self.events:
            if ev.name in names and ev.wall >= since and (robot is None or ev.robot == robot):
                return ev
        return None

    def body(self, robot: int) -> dict[str, Any] | None:
        return next((r for r in self.truth.get("robots", []) if r.get("id") == robot), None)

    async def next_change(self, timeout: float) -> None:
        """Until something arrives, or `timeout` wall seconds."""
        self._changed.clear()
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(timeout):
                await self._changed.wait()

    async def wait(self, predicate: Callable[[], Any], timeout: float) -> Any:
        """The first truthy value of `predicate()`, re-checked on every arrival; None after
        `timeout` wall seconds."""
        try:
            async with asyncio.timeout(timeout):
                while not (value := predicate()):
                    self._changed.clear()
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(0.5):  # for conditions on wall time too
                            await self._changed.wait()
                return value
        except TimeoutError:
            return None
