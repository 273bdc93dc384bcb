"""`swarm-ctl watch`: one progress line per stretch of simulated time, plus lifecycle events.

An observer for runs that have no terminal of their own (the docker compose demo): it
reads the world's metrics and events, which no robot ever does (DESIGN rule 1), and can
ask the world to refresh a PNG snapshot at each line, on the world's host.
"""

from __future__ import annotations

import asyncio
import json
import signal
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

import zenoh

from world import net
from world.errors import PayloadError
from world.protocol import Keys, dumps, loads

MAX_MESSAGE = 1 << 20
QUIET_EVENTS = frozenset({"straggler", "straggler_rejoined"})
"""Counted in the progress line instead of printed one by one: a loaded machine has many."""
SILENCE_S = 5.0
"""Wall seconds without metrics after which the watcher says that the world is not there."""


@dataclass
class Watch:
    """Turns the metrics stream into lines; kept apart from Zenoh so that it is easy to test."""

    every: float
    out: TextIO
    next_t: float = 0.0
    stragglers: int = 0
    last_metrics: float = field(default_factory=time.monotonic)
    silent: bool = False

    def on_metrics(self, m: dict[str, Any]) -> bool:
        """Print a line if `every` simulated seconds have passed; True when one was printed."""
        self.last_metrics = time.monotonic()
        if self.silent:
            self.silent = False
            self._print("world metrics are back")
        t = float(m.get("t", 0.0))
        if t + 1e-9 < self.next_t - self.every:  # a fresh or reset world: time went back
            self.next_t = 0.0
        if t + 1e-9 < self.next_t:
            return False
        self.next_t = (t // self.every + 1) * self.every
        self._print(
            f"t={t:8.1f}s  robots alive {m.get('robots_alive', 0)} inert "
            f"{m.get('robots_inert', 0)}  clusters {m.get('clusters', 0)}  largest "
            f"{m.get('largest', 0)}/{m.get('cubes', 0)}  stragglers {m.get('stragglers', [])} "
            f"({self.stragglers} skips)  rejected {m.get('rejected_total', 0)}"
        )
        return True

    def on_event(self, e: dict[str, Any]) -> None:
        name = str(e.get("event", "?"))
        if name in QUIET_EVENTS:
            self.stragglers += name == "straggler"
            return
        who = f" robot {e['id']}" if "id" in e else ""
        detail = f" {json.dumps(e['detail'])}" if e.get("detail") else ""
        self._print(f"event t={float(e.get('t', 0.0)):.1f}s {name}{who}{detail}")

    def check_silence(self) -> None:
        if not self.silent and time.monotonic() - self.last_metrics > SILENCE_S:
            self.silent = True
            self._print(f"no world metrics for {SILENCE_S:.0f} s: is the world running?")

    def _print(self, line: str) -> None:
        print(f"progress {line}", file=self.out, flush=True)


async def run(
    session: zenoh.Session,
    keys: Keys,
    *,
    every: float,
    snapshot: str | None,
    out: TextIO,
) -> int:
    """Print progress until SIGINT or SIGTERM."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    watch = Watch(every, out)
    lines: asyncio.Queue[float] = asyncio.Queue()

    def on_metrics(sample: zenoh.Sample) -> None:
        try:
            m = loads(sample.payload.to_bytes(), MAX_MESSAGE)
        except PayloadError:
            return
        if watch.on_metrics(m) and snapshot:
            lines.put_nowait(float(m.get("t", 0.0)))

    def on_event(sample: zenoh.Sample) -> None:
        try:
            watch.on_event(loads(sample.payload.to_bytes(), MAX_MESSAGE))
        except PayloadError:
            return

    subs = [
        session.declare_subscriber(keys.metrics, net.to_loop(loop, on_metrics)),
        session.declare_subscriber(keys.events, net.to_loop(loop, on_event)),
    ]
    watch._print(f"watching world {keys.world!r}: a line every {every:g} simulated seconds")
    try:
        while not stop.is_set():
            try:
                async with asyncio.timeout(1.0):
                    await lines.get()
            except TimeoutError:
                watch.check_silence()
                continue
            if snapshot:
                await _snapshot(session, keys, snapshot, watch)
    finally:
        for sub in subs:
            sub.undeclare()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    return 0


async def _snapshot(session: zenoh.Session, keys: Keys, path: str, w: Watch) -> None:
    """Ask the world for a PNG; a refusal is reported once per line, never fatal."""
    fields = {"path": path, "overwrite": True}  # relative to its --out-dir
    replies = await net.query(session, keys.admin("snapshot"), dumps(fields), timeout=5.0)
    if not replies or replies[0].ok is None:
        err = replies[0].err if replies else None
        w._print(f"snapshot refused: {err.payload.to_string() if err else 'no answer'}")
