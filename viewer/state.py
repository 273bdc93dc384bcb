"""What the page shows, built from observer data: shared by the live viewer and the replay.

`LiveState` gathers the latest of every stream (Zenoh callbacks hand it raw samples on the
event loop); `state_message` turns a truth message plus the robots' LCDs and statuses into
the one JSON shape the page draws, whether it came from the network or from a recording.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from viewer import parse
from viewer.frames import own_to_arena
from world.errors import PayloadError
from world.model import robot_hue

SERIES_LIMIT = 4000
"""Chart points kept; beyond it every other point is dropped (the chart stays readable)."""
SERIES_SENT = 600
EVENTS_KEPT = 12
ROBOT_FORGET_S = 10.0
"""A robot with no body, no liveliness token and no LCD or status for this long leaves the page."""


class Series:
    """Largest-cluster fraction and cluster count over simulated time, bounded in size."""

    def __init__(self) -> None:
        self.points: list[tuple[float, float, int]] = []

    def add(self, t: float, fraction: float, clusters: int) -> None:
        if self.points and t < self.points[-1][0] - 1e-6:
            self.points = []  # time went back: a restarted world, a new run
        if self.points and t <= self.points[-1][0]:
            self.points[-1] = (t, fraction, clusters)
            return
        self.points.append((t, fraction, clusters))
        if len(self.points) > SERIES_LIMIT:
            self.points = self.points[::2] if len(self.points) % 2 else self.points[1::2]

    def sample(self, limit: int = SERIES_SENT) -> list[list[float]]:
        """At most `limit` points, evenly strided, always ending with the latest."""
        pts = self.points
        if len(pts) > limit:
            step = len(pts) / limit
            pts = [pts[int(i * step)] for i in range(limit - 1)] + [pts[-1]]
        return [[round(t, 3), round(f, 4), c] for t, f, c in pts]


def robot_views(
    truth: dict[str, Any] | None,
    lcds: dict[int, list[str]],
    statuses: dict[int, dict[str, Any]],
    processes: set[int] | None,
) -> list[dict[str, Any]]:
    """One entry per robot on the page: its body (if the world has one), process, LCD, mind.

    The believed cluster point is mapped into the arena (viewer.frames) when the body is known.
    """
    bodies = {r["id"]: r for r in (truth or {}).get("robots", [])}
    ids = sorted(set(bodies) | set(lcds) | set(statuses) | (processes or set()))
    out = []
    for rid in ids:
        body = bodies.get(rid)
        status = statuses.get(rid) or {}
        point = status.get("cluster_point")
        cluster = None
        if body is not None and point is not None:
            cluster = [round(v, 4) for v in own_to_arena(body["pose"], body["odometry"], point)]
        out.append(
            {
                "id": rid,
                "hue": body["hue"] if body else robot_hue(rid),
                "body": None
                if body is None
                else {
                    "pose": [round(v, 4) for v in body["pose"]],
                    "status": body["status"],
                    "radius": body["radius"],
                    "stalled": body["stalled"],
                },
                "process": None if processes is None else rid in processes,
                "lcd": lcds.get(rid),
                "behavior": status.get("behavior"),
                "cluster": cluster,
                "frame_t": status.get("frame_t"),
                "detections": status.get("detections", []),
            }
        )
    return out


def state_message(
    truth: dict[str, Any] | None,
    metrics: dict[str, Any] | None,
    robots: list[dict[str, Any]],
    events: list[dict[str, Any]],
    **extra: Any,
) -> dict[str, Any]:
    """The `state` message of the page (see viewer/static/app.js)."""
    return {
        "type": "state",
        "t": truth["t"] if truth else None,
        "arena": truth["arena"] if truth else None,
        "cube_size": truth["cube_size"] if truth else None,
        "cubes": [[round(v, 4) for v in c] for c in truth["cubes"]] if truth else [],
        "robots": robots,
        "metrics": metrics,
        "events": events[-EVENTS_KEPT:],
        **extra,
    }


@dataclass
class RobotSeen:
    lcd: list[str] | None = None
    status: dict[str, Any] | None = None
    camera: dict[str, Any] | None = None
    """{"t", "png" (base64), "shape"} of the latest frame fetched for the page."""
    wall: float = 0.0


class LiveState:
    """The latest of every observer stream; bad samples are counted by stream and dropped."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.now = clock
        self.truth: dict[str, Any] | None = None
        self._raw_truth: bytes | None = None
        self.metrics: dict[str, Any] | None = None
        self.series = Series()
        self.events: deque[dict[str, Any]] = deque(maxlen=EVENTS_KEPT)
        self.robots: dict[int, RobotSeen] = {}
        self.processes: set[int] = set()
        self.world_up = False
        self.clock: dict[str, Any] | None = None
        self._raw_clock: bytes | None = None
        self._rate: deque[tuple[float, float]] = deque(maxlen=32)
        self.rejected: Counter[str] = Counter()
        self.version = 0
        """Bumped on every change the page would show."""
        self._view: tuple[int, dict[str, Any]] | None = None

    def _changed(self) -> None:
        self.version += 1

    # samples (called on the event loop) ------------------------------------------------------
    def on_truth(self, payload: bytes) -> None:
        """Kept raw: only the latest is parsed, when the page asks, however fast truth comes."""
        if len(payload) > parse.MAX_TRUTH_BYTES:
            self.rejected["truth"] += 1
            return
        self._raw_truth = payload
        self._changed()

    def on_clock(self, payload: bytes) -> None:
        self._raw_clock = payload[: parse.MAX_SMALL_BYTES + 1]
        self._changed()

    def on_metrics(self, payload: bytes) -> None:
        try:
            m = parse.metrics(payload)
        except PayloadError:
            self.rejected["metrics"] += 1
            return
        if self.metrics and m["t"] < self.metrics["t"] - 1e-6:
            self._rate.clear()
        self.metrics = m
        self.series.add(m["t"], m["largest_fraction"], m["clusters"])
        self._rate.append((self.now(), m["t"]))
        self._changed()

    def on_event(self, payload: bytes) -> None:
        try:
            self.events.append(parse.event(payload))
        except PayloadError:
            self.rejected["events"] += 1
            return
        self._changed()

    def on_robot(self, kind: str, key: str, payload: bytes) -> None:
        """An LCD ("lcd") or telemetry ("status") sample of some robot."""
        try:
            msg = parse.lcd(key, payload) if kind == "lcd" else parse.status(key, payload)
        except PayloadError:
            self.rejected[kind] += 1
            return
        seen = self.robots.setdefault(msg["id"], RobotSeen())
        if kind == "lcd":
            seen.lcd = msg["lines"]
        else:
            seen.status = msg
        seen.wall = self.now()
        self._changed()

    def on_world_token(self, present: bool) -> None:
        self.world_up = present
        self._changed()

    def on_robot_token(self, robot_id: int, present: bool) -> None:
        if present:
            self.processes.add(robot_id)
        else:
            self.processes.discard(robot_id)
        self._changed()

    def on_camera(self, robot_id: int, frame: dict[str, Any]) -> None:
        self.robots.setdefault(robot_id, RobotSeen()).camera = frame
        self._changed()

    # the page --------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Parse the latest raw truth and clock, if new."""
        if self._raw_truth is not None:
            raw, self._raw_truth = self._raw_truth, None
            try:
                self.truth = parse.truth(raw)
            except PayloadError:
                self.rejected["truth"] += 1
        if self._raw_clock is not None:
            raw, self._raw_clock = self._raw_clock, None
            try:
                self.clock = parse.clock(raw)
            except PayloadError:
                self.rejected["clock"] += 1
        self._forget()

    def _forget(self) -> None:
        bodies = {r["id"] for r in (self.truth or {}).get("robots", [])}
        old = self.now() - ROBOT_FORGET_S
        for rid in [
            r
            for r, seen in self.robots.items()
            if r not in bodies and r not in self.processes and seen.wall < old
        ]:
            del self.robots[rid]

    def measured_speed(self) -> float | None:
        """Simulated seconds per wall second over the last few metrics messages."""
        if len(self._rate) < 2:
            return None
        (w0, t0), (w1, t1) = self._rate[0], self._rate[-1]
        return round((t1 - t0) / (w1 - w0), 2) if w1 - w0 > 0.2 else None

    def view(self) -> dict[str, Any]:
        """The page's state message (built once per change, however many pages are open)."""
        self.refresh()
        if self._view is not None and self._view[0] == self.version:
            return self._view[1]
        robots = robot_views(
            self.truth,
            {r: s.lcd for r, s in self.robots.items() if s.lcd is not None},
            {r: s.status for r, s in self.robots.items() if s.status is not None},
            self.processes,
        )
        clock = dict(self.clock or {})
        clock["measured_speed"] = self.measured_speed()
        msg = state_message(
            self.truth,
            self.metrics,
            robots,
            list(self.events),
            world_up=self.world_up,
            clock=clock,
            rejected=sum(self.rejected.values()),
        )
        self._view = (self.version, msg)
        return msg
