"""Recording a run to MCAP and reading it back.

MCAP (https://mcap.dev) is an open container that Foxglove, the `mcap` CLI and libraries
in several languages read.  Every channel carries JSON (message encoding "json") with a
JSON schema (schema encoding "jsonschema"):

| topic | schema | what |
|---|---|---|
| `/truth` | `swarm.Truth` | each `observe/truth` message (docs/protocol.md) |
| `/metrics` | `swarm.Metrics` | each `observe/metrics` message |
| `/events` | `swarm.Event` | each `observe/events` message |
| `/robot/<id>/lcd` | `swarm.LCD` | the robot's LCD puts |
| `/robot/<id>/status` | `swarm.Status` | the robot's telemetry (robotics/telemetry.py) |
| `/scene` | `foxglove.SceneUpdate` | the truth as a 3D scene, for Foxglove's 3D panel |

Log times are simulated time in nanoseconds (robot messages get the world time of the
latest truth when they arrive, since a robot's own clock is not to be trusted); publish
times are wall time.  A metadata record "swarm" names the world and the format version.
The world writes truth, metrics and events itself (a `WorldServer` tap), so nothing is lost
to the network, and the final state is the last `/truth` message.
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import json
import logging
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zenoh
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from viewer import parse, scene
from viewer.errors import RecordingError
from viewer.frames import own_to_arena
from world.errors import PayloadError
from world.net import to_loop
from world.protocol import Keys, dumps

log = logging.getLogger("swarm.record")
FORMAT = "swarm-recording/1"
TRUTH, METRICS, EVENTS, SCENE = "/truth", "/metrics", "/events", "/scene"
MAX_LOG_TIME_S = 1.8e10
"""MCAP times are unsigned 64-bit nanoseconds: about 584 years."""


def lcd_topic(robot_id: int) -> str:
    return f"/robot/{robot_id}/lcd"


def status_topic(robot_id: int) -> str:
    return f"/robot/{robot_id}/status"


def _object(title: str, props: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": props,
        "required": required,
    }


_NUM, _INT, _STR = {"type": "number"}, {"type": "integer"}, {"type": "string"}
_TRIPLE = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
SCHEMAS: dict[str, dict[str, Any]] = {
    "swarm.Truth": _object(
        "swarm.Truth",
        {
            "t": _NUM,
            "arena": {
                "type": "object",
                "properties": {"width": _NUM, "height": _NUM, "walls": {"type": "array"}},
            },
            "cube_size": _NUM,
            "cubes": {"type": "array", "items": _TRIPLE},
            "robots": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "id": _INT,
                        "pose": _TRIPLE,
                        "status": {"enum": ["alive", "inert"]},
                        "odometry": _TRIPLE,
                        "hue": _NUM,
                        "radius": _NUM,
                        "stalled": {"type": "boolean"},
                    },
                },
            },
        },
        ["t", "arena", "cube_size", "cubes", "robots"],
    ),
    "swarm.Metrics": _object(
        "swarm.Metrics",
        {
            "t": _NUM,
            "cubes": _INT,
            "clusters": _INT,
            "largest": _INT,
            "largest_fraction": _NUM,
            "single_cluster": {"type": "boolean"},
            "robots_alive": _INT,
            "robots_inert": _INT,
        },
        ["t", "clusters", "largest_fraction"],
    ),
    "swarm.Event": _object(
        "swarm.Event",
        {"event": _STR, "t": _NUM, "wall": _NUM, "id": _INT, "detail": {"type": "object"}},
        ["event", "t"],
    ),
    "swarm.LCD": _object(
        "swarm.LCD",
        {"id": _INT, "t": _NUM, "lines": {"type": "array", "items": _STR, "maxItems": 7}},
        ["id", "lines"],
    ),
    "swarm.Status": _object(
        "swarm.Status",
        {
            "id": _INT,
            "t": _NUM,
            "behavior": {"type": ["string", "null"]},
            "cluster_point": {"type": ["array", "null"], "items": _NUM},
            "frame_t": {"type": ["number", "null"]},
            "detections": {
                "type": "array",
                "items": {"type": "array", "items": _INT, "minItems": 3, "maxItems": 3},
            },
        },
        ["id", "behavior", "cluster_point", "detections"],
    ),
    scene.SCHEMA_NAME: scene.SCHEMA,
}
TOPIC_SCHEMA = {TRUTH: "swarm.Truth", METRICS: "swarm.Metrics", EVENTS: "swarm.Event"}


def _ns(t: float) -> int:
    return round(min(max(t, 0.0), MAX_LOG_TIME_S) * 1e9)


class Recorder:
    """Writes one run to an MCAP file; `tap` plugs into `WorldServer.taps`."""

    def __init__(self, path: str | Path, world: str = "default", with_scene: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = self.path.open("wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="swarm-clustering viewer.recording")
        self._writer.add_metadata("swarm", {"format": FORMAT, "world": world})
        self._schemas = {
            name: self._writer.register_schema(name, "jsonschema", json.dumps(body).encode())
            for name, body in SCHEMAS.items()
        }
        self._channels: dict[str, int] = {}
        self.with_scene = with_scene
        self.counts: Counter[str] = Counter()
        self.rejected = 0
        self._statuses: dict[int, dict[str, Any]] = {}
        self._t = 0.0
        self._subs: list[Any] = []
        self._closed = False

    def _channel(self, topic: str, schema: str) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic, "json", self._schemas[schema]
            )
        return self._channels[topic]

    def _add(self, topic: str, schema: str, t: float, msg: dict[str, Any]) -> None:
        if self._closed:
            return
        self._writer.add_message(
            self._channel(topic, schema),
            log_time=_ns(t),
            data=dumps(msg),
            publish_time=time.time_ns(),
            sequence=self.counts[topic],
        )
        self.counts[topic] += 1

    def tap(self, kind: str, msg: dict[str, Any]) -> None:
        """A world observation ("truth", "metrics" or "event"), trusted: the world's own."""
        if kind == "truth":
            self._t = float(msg["t"])
            self._add(TRUTH, "swarm.Truth", self._t, msg)
            if self.with_scene:
                self._add(
                    SCENE, scene.SCHEMA_NAME, self._t, scene.scene_update(msg, self._statuses)
                )
        elif kind == "metrics":
            self._add(METRICS, "swarm.Metrics", float(msg["t"]), msg)
        elif kind == "event":
            self._add(EVENTS, "swarm.Event", float(msg["t"]), msg)

    def robot_sample(self, kind: str, key: str, payload: bytes) -> None:
        """An LCD or status sample from the network: validated, then stamped with world time."""
        try:
            msg = parse.lcd(key, payload) if kind == "lcd" else parse.status(key, payload)
        except PayloadError:
            self.rejected += 1
            return
        rid = msg["id"]
        if kind == "lcd":
            self._add(lcd_topic(rid), "swarm.LCD", self._t, msg)
        else:
            self._statuses[rid] = msg
            self._add(status_topic(rid), "swarm.Status", self._t, msg)

    def subscribe(self, session: zenoh.Session, keys: Keys) -> None:
        """Record every robot's LCD and status (call on the loop that runs the world)."""
        loop = asyncio.get_running_loop()

        def on(kind: str) -> Callable[[zenoh.Sample], None]:
            return lambda s: self.robot_sample(kind, str(s.key_expr), s.payload.to_bytes())

        self._subs = [
            session.declare_subscriber(f"{keys.root}/robot/*/lcd", to_loop(loop, on("lcd"))),
            session.declare_subscriber(f"{keys.root}/robot/*/status", to_loop(loop, on("status"))),
        ]

    def close(self) -> None:
        if self._closed:
            return
        for sub in self._subs:
            with contextlib.suppress(zenoh.ZError):
                sub.undeclare()
        self._closed = True
        self._writer.finish()
        self._file.close()
        log.info("recorded %s: %s", self.path, dict(self.counts))


Stamped = list[tuple[float, dict[str, Any]]]


@dataclass
class Recording:
    """A whole recording in memory, validated, with look-ups by simulated time."""

    truths: Stamped = field(default_factory=list)
    metrics: Stamped = field(default_factory=list)
    events: Stamped = field(default_factory=list)
    lcds: dict[int, Stamped] = field(default_factory=dict)
    statuses: dict[int, Stamped] = field(default_factory=dict)
    meta: dict[str, str] = field(default_factory=dict)
    rejected: int = 0

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        rec = cls()
        try:
            with Path(path).open("rb") as f:
                reader = make_reader(f)
                for record in reader.iter_metadata():
                    if record.name == "swarm":
                        rec.meta = dict(record.metadata)
                for _schema, channel, message in reader.iter_messages(log_time_order=True):
                    rec._add(channel.topic, message.log_time / 1e9, message.data)
        except (OSError, ValueError, EOFError) as exc:
            raise RecordingError(f"cannot read recording {path}: {exc}") from exc
        except Exception as exc:  # the mcap package raises its own types for corrupt files
            raise RecordingError(f"cannot read recording {path}: {exc!r}") from exc
        if not rec.truths:
            raise RecordingError(f"recording {path} holds no ground truth ({TRUTH})")
        return rec

    def _add(self, topic: str, t: float, data: bytes) -> None:
        try:
            if topic == TRUTH:
                self.truths.append((t, parse.truth(data)))
            elif topic == METRICS:
                self.metrics.append((t, parse.metrics(data)))
            elif topic == EVENTS:
                self.events.append((t, parse.event(data)))
            elif topic.startswith("/robot/") and topic.endswith(("/lcd", "/status")):
                key = "swarm/recorded" + topic
                if topic.endswith("/lcd"):
                    msg = parse.lcd(key, data)
                    self.lcds.setdefault(msg["id"], []).append((t, msg))
                else:
                    msg = parse.status(key, data)
                    self.statuses.setdefault(msg["id"], []).append((t, msg))
        except PayloadError:
            self.rejected += 1

    @property
    def t0(self) -> float:
        return self.truths[0][0]

    @property
    def t1(self) -> float:
        return self.truths[-1][0]

    @property
    def final_truth(self) -> dict[str, Any]:
        return self.truths[-1][1]

    def truth_at(self, t: float) -> dict[str, Any]:
        """The latest truth at or before `t` (the first one before the recording starts)."""
        return latest(self.truths, t) or self.truths[0][1]

    def robot_ids(self) -> list[int]:
        return sorted(set(self.lcds) | set(self.statuses))

    def cluster_point(self, robot: dict[str, Any], t: float) -> tuple[float, float] | None:
        """Where a robot of a truth at `t` has its cluster point, in the arena: its latest
        telemetry gives the point in its own frame (thesis 6.1.1), the truth its pose.
        None for a robot without a point yet."""
        status = latest(self.statuses.get(robot["id"], []), t) or {}
        point = status.get("cluster_point")
        return own_to_arena(robot["pose"], robot["odometry"], point) if point else None


def latest(series: Stamped, t: float) -> dict[str, Any] | None:
    """The last message of a time-ordered series stamped at or before `t`."""
    i = bisect.bisect_right(series, t, key=lambda item: item[0])
    return series[i - 1][1] if i else None


def until(series: Stamped, t: float) -> Stamped:
    """The messages of a time-ordered series stamped at or before `t`."""
    return series[: bisect.bisect_right(series, t, key=lambda item: item[0])]
