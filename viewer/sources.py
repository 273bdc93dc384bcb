"""Where a page's data comes from: a live swarm or a recording, behind one interface.

Each open page gets a `View`; `poll()` returns the messages to send it now (at most one
state, a chart series now and then, new camera frames) and `command()` carries out one
validated request.  The web layer (viewer/web.py) knows nothing else about either source.
"""

from __future__ import annotations

import bisect
import math
import time
from abc import ABC, abstractmethod
from typing import Any

from viewer.commands import Command
from viewer.live import AdminError, LiveFeed
from viewer.recording import Recording, latest, until
from viewer.state import Series, robot_views, state_message

SERIES_EVERY_S = 1.0
STATE_REPEAT_S = 2.0
"""An unchanged state is sent again this often, so a page notices that the viewer lives."""


def reply(op: str, ok: bool, message: str = "") -> dict[str, Any]:
    return {"type": "reply", "op": op, "ok": ok, "message": message}


class View(ABC):
    @abstractmethod
    def poll(self) -> list[dict[str, Any]]:
        """Messages due for this page now."""

    @abstractmethod
    async def command(self, cmd: Command) -> dict[str, Any]:
        """Carry out a request; the reply message for the page."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """The page went away."""


class Source(ABC):
    @abstractmethod
    def hello(self) -> dict[str, Any]:
        """The first message of every page: which mode, which world."""

    @abstractmethod
    def open_view(self) -> View: ...


# live ----------------------------------------------------------------------------------------
class LiveSource(Source):
    def __init__(self, feed: LiveFeed) -> None:
        self.feed = feed

    def hello(self) -> dict[str, Any]:
        return {
            "type": "hello",
            "mode": "live",
            "world": self.feed.keys.world,
            "admin": self.feed.controls,
        }

    def open_view(self) -> View:
        return LiveView(self.feed)


class LiveView(View):
    def __init__(self, feed: LiveFeed) -> None:
        self.feed, self.state = feed, feed.state
        self._version = -1
        self._state_at = -math.inf
        self._series_at = -math.inf
        self._cameras: dict[int, float] = {}
        feed.viewers += 1

    def close(self) -> None:
        self.feed.viewers -= 1

    def poll(self) -> list[dict[str, Any]]:
        now = time.monotonic()
        out = []
        if self.state.version != self._version or now - self._state_at >= STATE_REPEAT_S:
            out.append(self.state.view())
            self._version, self._state_at = self.state.version, now
        if now - self._series_at >= SERIES_EVERY_S:
            out.append({"type": "series", "points": self.state.series.sample()})
            self._series_at = now
        for rid, seen in list(self.state.robots.items()):
            cam = seen.camera
            if cam is not None and self._cameras.get(rid) != cam["t"]:
                self._cameras[rid] = cam["t"]
                out.append({"type": "camera", "id": rid, **cam})
        return out

    async def command(self, cmd: Command) -> dict[str, Any]:
        if cmd.op == "key":
            assert cmd.robot_id is not None and cmd.key is not None
            try:
                self.feed.press(cmd.robot_id, cmd.key)
            except AdminError as exc:
                return reply("key", False, str(exc))
            return reply("key", True, f"KEY{cmd.key} pressed on robot {cmd.robot_id}")
        if cmd.op == "seek":
            return reply("seek", False, "seek is for replays")
        fields = {"speed": cmd.value} if cmd.op == "speed" else {}
        try:
            status = await self.feed.admin(cmd.op, **fields)
        except AdminError as exc:
            return reply(cmd.op, False, str(exc))
        return reply(
            cmd.op,
            True,
            f"world {cmd.op}: paused={status.get('paused')} speed={status.get('speed')}",
        )


# replay --------------------------------------------------------------------------------------
class ReplaySource(Source):
    def __init__(self, recording: Recording, name: str) -> None:
        self.rec, self.name = recording, name
        series = Series()
        for _t, m in recording.metrics:
            series.add(m["t"], m["largest_fraction"], m["clusters"])
        self.points = series.points

    def hello(self) -> dict[str, Any]:
        return {
            "type": "hello",
            "mode": "replay",
            "world": self.rec.meta.get("world", "?"),
            "file": self.name,
            "admin": False,
            "t0": self.rec.t0,
            "t1": self.rec.t1,
        }

    def open_view(self) -> View:
        return ReplayView(self)

    def state_at(self, t: float, playing: bool, rate: float) -> dict[str, Any]:
        rec = self.rec
        truth = rec.truth_at(t)
        lcds = {rid: m["lines"] for rid, s in rec.lcds.items() if (m := latest(s, t))}
        statuses = {rid: m for rid, s in rec.statuses.items() if (m := latest(s, t))}
        return state_message(
            truth,
            latest(rec.metrics, t),
            robot_views(truth, lcds, statuses, None),
            [m for _t, m in until(rec.events, t)[-12:]],
            world_up=True,
            clock={"mode": "replay", "speed": rate, "paused": not playing, "measured_speed": None},
            replay={"t": t, "t0": rec.t0, "t1": rec.t1, "playing": playing, "rate": rate},
            rejected=rec.rejected,
        )

    def series_at(self, t: float) -> list[list[float]]:
        series = Series()
        series.points = self.points[: bisect.bisect_right(self.points, t, key=lambda p: p[0])]
        return series.sample()


class ReplayView(View):
    """One page's playback: its own cursor, rate and play/pause."""

    def __init__(self, source: ReplaySource) -> None:
        self.source = source
        self.t = source.rec.t0
        self.playing, self.rate = True, 1.0
        self._wall = time.monotonic()
        self._dirty = True
        self._series_at = -math.inf

    def poll(self) -> list[dict[str, Any]]:
        now = time.monotonic()
        if self.playing:
            self.t = min(self.t + (now - self._wall) * self.rate, self.source.rec.t1)
            self.playing = self.t < self.source.rec.t1
            self._dirty = True
        self._wall = now
        out = []
        if self._dirty:
            out.append(self.source.state_at(self.t, self.playing, self.rate))
            self._dirty = False
            if now - self._series_at >= SERIES_EVERY_S / 2:
                out.append({"type": "series", "points": self.source.series_at(self.t)})
                self._series_at = now
        return out

    async def command(self, cmd: Command) -> dict[str, Any]:
        rec = self.source.rec
        self._dirty = True
        self._series_at = -math.inf
        if cmd.op == "seek":
            assert cmd.value is not None
            self.t = min(max(cmd.value, rec.t0), rec.t1)
        elif cmd.op == "pause":
            self.playing = False
        elif cmd.op == "resume":
            if self.t >= rec.t1:
                self.t = rec.t0
            self.playing = True
        elif cmd.op == "speed":
            assert cmd.value is not None
            self.rate = cmd.value
        else:
            return reply(cmd.op, False, "a replay cannot press robot keys")
        self._wall = time.monotonic()
        return reply(cmd.op, True, f"replay at t={self.t:.1f} s, rate {self.rate:g}")
