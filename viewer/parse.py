"""Validated parsing of everything the viewer and the recorder read from Zenoh.

Any peer on a shared network can publish on `observe/*` or a robot's `lcd` and `status`
keys, so each payload is bounded in size, decoded with `world.protocol.loads` (no NaN, no
inf) and rebuilt field by field into a known shape.  Whatever fails raises `PayloadError`;
callers count it and carry on.  The shapes are those of docs/protocol.md.
"""

from __future__ import annotations

from typing import Any

from world.errors import PayloadError
from world.protocol import get_float, get_int, get_str, loads, robot_id_from_key

MAX_TRUTH_BYTES = 8 << 20
MAX_SMALL_BYTES = 4096
MAX_METRICS_BYTES = 64 << 10
MAX_EVENT_BYTES = 16 << 10
MAX_CUBES = 5000
MAX_ROBOTS = 1000
MAX_WALLS = 1000
LCD_LINES, LCD_COLUMNS = 7, 32
MAX_DETECTIONS = 8
BIG = 1e6
"""Bound of any coordinate (m): far beyond any arena, short of overflow."""


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PayloadError(f"{what} must be a finite number")
    return get_float({what: value}, what, lo=-BIG, hi=BIG)


def _triple(value: Any, what: str) -> list[float]:
    if not isinstance(value, list) or len(value) != 3:
        raise PayloadError(f"{what} must be a list [x, y, theta]")
    return [_number(v, what) for v in value]


def _list(obj: dict[str, Any], name: str, limit: int) -> list[Any]:
    value = obj.get(name)
    if not isinstance(value, list) or len(value) > limit:
        raise PayloadError(f"field {name!r} must be a list of at most {limit} items")
    return value


def _dict(value: Any, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise PayloadError(f"{what} must be a JSON object")
    return value


def truth(payload: bytes) -> dict[str, Any]:
    """An `observe/truth` message."""
    return truth_obj(loads(payload, MAX_TRUTH_BYTES))


def truth_obj(msg: dict[str, Any]) -> dict[str, Any]:
    arena = _dict(msg.get("arena"), "arena")
    walls = []
    for wall in _list(arena, "walls", MAX_WALLS):
        w = _dict(wall, "wall")
        walls.append(
            {
                "x1": get_float(w, "x1", lo=-BIG, hi=BIG),
                "y1": get_float(w, "y1", lo=-BIG, hi=BIG),
                "x2": get_float(w, "x2", lo=-BIG, hi=BIG),
                "y2": get_float(w, "y2", lo=-BIG, hi=BIG),
                "thickness": get_float(w, "thickness", lo=0.0, hi=10.0, default=0.02),
            }
        )
    robots = []
    for entry in _list(msg, "robots", MAX_ROBOTS):
        r = _dict(entry, "robot")
        robots.append(
            {
                "id": get_int(r, "id", lo=0, hi=9999),
                "pose": _triple(r.get("pose"), "robot pose"),
                "status": get_str(r, "status", choices=("alive", "inert")),
                "odometry": _triple(r.get("odometry"), "robot odometry"),
                "hue": get_float(r, "hue", lo=0.0, hi=360.0, default=210.0),
                "radius": get_float(r, "radius", lo=0.001, hi=10.0, default=0.06),
                "stalled": r.get("stalled") is True,
            }
        )
    return {
        "t": get_float(msg, "t", lo=0.0, hi=1e12),
        "arena": {
            "width": get_float(arena, "width", lo=0.01, hi=1000.0),
            "height": get_float(arena, "height", lo=0.01, hi=1000.0),
            "walls": walls,
        },
        "cube_size": get_float(msg, "cube_size", lo=0.001, hi=10.0),
        "cubes": [_triple(c, "cube pose") for c in _list(msg, "cubes", MAX_CUBES)],
        "robots": robots,
    }


METRIC_INTS = ("seq", "cubes", "clusters", "largest", "robots_alive", "robots_inert")


def metrics(payload: bytes) -> dict[str, Any]:
    """An `observe/metrics` message, reduced to the figures the viewer shows."""
    msg = loads(payload, MAX_METRICS_BYTES)
    out: dict[str, Any] = {
        "t": get_float(msg, "t", lo=0.0, hi=1e12),
        "largest_fraction": get_float(msg, "largest_fraction", lo=0.0, hi=1.0),
        "single_cluster": msg.get("single_cluster") is True,
        "rejected_total": get_int(msg, "rejected_total", lo=0, hi=2**62, default=0),
    }
    for name in METRIC_INTS:
        out[name] = get_int(msg, name, lo=0, hi=2**62, default=0)
    return out


def event(payload: bytes) -> dict[str, Any]:
    """An `observe/events` message; `detail` is kept only as a short text."""
    msg = loads(payload, MAX_EVENT_BYTES)
    out: dict[str, Any] = {
        "event": get_str(msg, "event", max_len=64),
        "t": get_float(msg, "t", lo=0.0, hi=1e12),
    }
    if msg.get("id") is not None:
        out["id"] = get_int(msg, "id", lo=0, hi=9999)
    return out


def _key_id(key: str, msg: dict[str, Any]) -> int:
    rid = robot_id_from_key(key, "robot")
    if get_int(msg, "id", lo=0, hi=9999) != rid:
        raise PayloadError(f"id {msg.get('id')!r} does not match the key {key!r}")
    return rid


def lcd(key: str, payload: bytes) -> dict[str, Any]:
    """A `robot/<id>/lcd` message: 7 lines of at most 32 characters."""
    msg = loads(payload, MAX_SMALL_BYTES)
    rid = _key_id(key, msg)
    lines = _list(msg, "lines", LCD_LINES)
    if not all(isinstance(line, str) and len(line) <= LCD_COLUMNS for line in lines):
        raise PayloadError(f"LCD lines must be strings of at most {LCD_COLUMNS} characters")
    return {"id": rid, "t": get_float(msg, "t", lo=0.0, hi=1e12), "lines": list(lines)}


def status(key: str, payload: bytes) -> dict[str, Any]:
    """A `robot/<id>/status` message (robotics/telemetry.py)."""
    msg = loads(payload, MAX_SMALL_BYTES)
    rid = _key_id(key, msg)
    behavior = msg.get("behavior")
    if behavior is not None:
        behavior = get_str(msg, "behavior", max_len=32)
    point = msg.get("cluster_point")
    if point is not None:
        if not isinstance(point, list) or len(point) != 2:
            raise PayloadError("cluster_point must be [x, y] or null")
        point = [_number(v, "cluster point") for v in point]
    frame_t = msg.get("frame_t")
    if frame_t is not None:
        frame_t = get_float(msg, "frame_t", lo=0.0, hi=1e12)
    detections = []
    for det in _list(msg, "detections", MAX_DETECTIONS):
        if not (isinstance(det, list) and len(det) == 3):
            raise PayloadError("a detection must be [row, start, end]")
        row, start, end = (get_int({"v": v}, "v", lo=0, hi=4096) for v in det)
        if end < start:
            raise PayloadError("a detection must have start <= end")
        detections.append([row, start, end])
    return {
        "id": rid,
        "t": get_float(msg, "t", lo=0.0, hi=1e12),
        "behavior": behavior,
        "cluster_point": point,
        "frame_t": frame_t,
        "detections": detections,
    }


def clock(payload: bytes) -> dict[str, Any]:
    """A `clock` message: only what the viewer shows (time, mode, speed, paused)."""
    msg = loads(payload, MAX_SMALL_BYTES)
    return {
        "t": get_float(msg, "t", lo=0.0, hi=1e12),
        "mode": get_str(msg, "mode", choices=("lockstep", "realtime")),
        "speed": get_float(msg, "speed", lo=1e-3, hi=1e4),
        "paused": msg.get("paused") is True,
    }


def camera_meta(attachment: bytes, size: int) -> dict[str, Any]:
    """The attachment of an `observe/camera/<id>` reply, checked against the payload size."""
    meta = loads(attachment, MAX_SMALL_BYTES)
    shape = meta.get("shape")
    if not (
        isinstance(shape, list)
        and len(shape) == 3
        and all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= 1024 for n in shape)
        and shape[2] == 3
        and shape[0] * shape[1] * 3 == size
    ):
        raise PayloadError(f"camera shape {shape!r} does not match {size} bytes of RGB")
    return {"t": get_float(meta, "t", lo=0.0, hi=1e12), "shape": shape}
