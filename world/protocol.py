"""The wire: key expressions, payload limits and validated parsing (docs/protocol.md).

Every key is rooted at ``swarm/<world>/`` so several worlds can share a network.
Payloads are UTF-8 JSON in SI units (metres, seconds, radians); camera frames are raw
RGB bytes with a JSON attachment.  Parsing here is the only way a listener reads a
payload: it bounds the size before decoding and rejects NaN, inf and wrong types.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from world.errors import PayloadError

PROTOCOL_VERSION = 1
MAX_COMMAND_BYTES = 4096
MAX_ADMIN_BYTES = 1 << 20
MAX_RADIO_BYTES = 1024
"""Radio payload limit, as the EyeNet radio carried short messages (thesis 2.1)."""
MAX_ROBOT_ID = 9999
_MISSING = object()


@dataclass(frozen=True)
class Keys:
    """Key expressions of one world; robots, world and observers all build theirs from here."""

    world: str = "default"

    @property
    def root(self) -> str:
        return f"swarm/{self.world}"

    # world -> everyone
    @property
    def clock(self) -> str:
        return f"{self.root}/clock"

    @property
    def world_alive(self) -> str:
        return f"{self.root}/world/alive"

    # observers only (rule 1: robots never read these)
    @property
    def truth(self) -> str:
        return f"{self.root}/observe/truth"

    @property
    def metrics(self) -> str:
        return f"{self.root}/observe/metrics"

    @property
    def events(self) -> str:
        return f"{self.root}/observe/events"

    def camera_view(self, robot_id: int | str) -> str:
        """Query: the latest frames the world rendered for a robot's camera (observers only)."""
        return f"{self.root}/observe/camera/{robot_id}"

    # the radio channel model (read by the Radio device to judge range, not by behaviours)
    @property
    def links(self) -> str:
        return f"{self.root}/radio/links"

    def radio(self, to: int | str, sender: int | str) -> str:
        """Robot to robot; `to` is an id or "all".  The sender is in the key, so an access
        control rule can bind each robot's credentials to its own `from/<id>` keys."""
        return f"{self.root}/radio/to/{to}/from/{sender}"

    def radio_inbox(self, to: int | str) -> str:
        return f"{self.root}/radio/to/{to}/from/*"

    # per robot
    def alive(self, robot_id: int | str) -> str:
        return f"{self.root}/alive/{robot_id}"

    def robot(self, robot_id: int | str) -> str:
        return f"{self.root}/robot/{robot_id}"

    def register(self, robot_id: int | str) -> str:
        return f"{self.robot(robot_id)}/register"

    def drive(self, robot_id: int | str) -> str:
        return f"{self.robot(robot_id)}/drive"

    def sensor(self, robot_id: int | str, name: str) -> str:
        return f"{self.robot(robot_id)}/sensor/{name}"

    def tick(self, robot_id: int | str) -> str:
        """World to one robot: its clock tick, in lockstep with its polled sensor state."""
        return f"{self.robot(robot_id)}/tick"

    def ack(self, robot_id: int | str) -> str:
        return f"{self.robot(robot_id)}/ack"

    def lcd(self, robot_id: int | str) -> str:
        return f"{self.robot(robot_id)}/lcd"

    def key(self, robot_id: int | str) -> str:
        return f"{self.robot(robot_id)}/key"

    def status(self, robot_id: int | str) -> str:
        """Robot telemetry for observers: behaviour, cluster point, detections (never sensing)."""
        return f"{self.robot(robot_id)}/status"

    def ctl(self, robot_id: int | str) -> str:
        """Operator control of a robot process (graceful shutdown), with the admin token."""
        return f"{self.robot(robot_id)}/ctl"

    @property
    def key_all(self) -> str:
        return f"{self.root}/robots/key"

    def admin(self, op: str) -> str:
        return f"{self.root}/admin/{op}"


SENSORS = ("camera", "psd", "odometry", "stall", "compass", "state")
ADMIN_OPS = (
    "status",
    "reset",
    "add_cubes",
    "remove_cubes",
    "checkpoint",
    "pause",
    "pause_at",
    "resume",
    "speed",
    "snapshot",
)


def robot_id_from_key(key: str, marker: str) -> int:
    """The integer robot id that follows `marker` in `key` (for wildcard listeners)."""
    parts = key.split("/")
    try:
        raw = parts[parts.index(marker) + 1]
    except (ValueError, IndexError) as exc:
        raise PayloadError(f"no robot id after {marker!r} in key {key!r}") from exc
    return parse_robot_id(raw)


def parse_robot_id(raw: Any) -> int:
    if isinstance(raw, bool):
        raise PayloadError(f"robot id must be an integer, not {raw!r}")
    try:
        value = int(raw)
    except (TypeError, ValueError) as exc:
        raise PayloadError(f"robot id must be an integer, not {raw!r}") from exc
    # Only the canonical decimal spelling: " 1", "01" or "１" must not alias robot 1
    # (a look-alike liveliness key could otherwise kill or impersonate it).
    if isinstance(raw, float) or not 0 <= value <= MAX_ROBOT_ID or str(value) != str(raw):
        raise PayloadError(f"robot id must be an integer in 0..{MAX_ROBOT_ID}, not {raw!r}")
    return value


def dumps(obj: Any) -> bytes:
    """Encode a payload; NaN and inf are refused on the way out too."""
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode("utf-8")


def _reject_constant(name: str) -> Any:
    raise PayloadError(f"{name} is not allowed in a payload")


def loads(payload: bytes, limit: int = MAX_COMMAND_BYTES) -> dict[str, Any]:
    """Decode a JSON object payload of at most `limit` bytes."""
    if len(payload) > limit:
        raise PayloadError(f"payload of {len(payload)} bytes exceeds the limit of {limit}")
    try:
        obj = json.loads(payload.decode("utf-8"), parse_constant=_reject_constant)
    except (ValueError, RecursionError) as exc:
        # ValueError covers UnicodeDecodeError, JSONDecodeError and integers of more than
        # sys.get_int_max_str_digits() digits (possible within MAX_ADMIN_BYTES).
        raise PayloadError(f"payload is not UTF-8 JSON: {exc}") from exc
    if not isinstance(obj, dict):
        raise PayloadError(f"payload must be a JSON object, not {type(obj).__name__}")
    return obj


def get_float(
    obj: dict[str, Any],
    name: str,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    default: float | None = None,
) -> float:
    """A finite number field within [lo, hi]; bools are not numbers here."""
    value = obj.get(name, _MISSING)
    if value is _MISSING:
        if default is None:
            raise PayloadError(f"missing field {name!r}")
        return default
    return number(value, name, lo=lo, hi=hi)


def number(value: Any, name: str, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """`value` as a finite float within [lo, hi], or PayloadError naming `name`.

    On every message's hot path, so exact type tests: JSON decodes numbers to int or
    float only, and a bool is neither here."""
    kind = type(value)
    if kind is int:
        try:
            value = float(value)
        except OverflowError:  # a JSON integer beyond the float range, e.g. 10**400
            raise PayloadError(f"field {name!r} must be finite") from None
    elif kind is not float:
        raise PayloadError(f"field {name!r} must be a number, not {kind.__name__}")
    if not math.isfinite(value):
        raise PayloadError(f"field {name!r} must be finite")
    if not lo <= value <= hi:
        raise PayloadError(f"field {name!r}={value} is outside [{lo}, {hi}]")
    return float(value)


def get_int(obj: dict[str, Any], name: str, *, lo: int, hi: int, default: int | None = None) -> int:
    if name not in obj:
        if default is None:
            raise PayloadError(f"missing field {name!r}")
        return default
    value = obj[name]
    if isinstance(value, bool) or not isinstance(value, int):
        raise PayloadError(f"field {name!r} must be an integer, not {type(value).__name__}")
    if not lo <= value <= hi:
        raise PayloadError(f"field {name!r}={value} is outside [{lo}, {hi}]")
    return value


def get_str(
    obj: dict[str, Any],
    name: str,
    *,
    max_len: int = 256,
    default: str | None = None,
    choices: tuple[str, ...] | None = None,
) -> str:
    if name not in obj:
        if default is None:
            raise PayloadError(f"missing field {name!r}")
        return default
    value = obj[name]
    if not isinstance(value, str) or len(value) > max_len:
        raise PayloadError(f"field {name!r} must be a string of at most {max_len} characters")
    if choices is not None and value not in choices:
        raise PayloadError(f"field {name!r}={value!r} is not one of {list(choices)}")
    return value


def get_pose(obj: dict[str, Any], name: str, *, bound: float = 1e4) -> tuple[float, float, float]:
    """An [x, y, theta] field."""
    value = obj.get(name)
    if not isinstance(value, list) or len(value) != 3:
        raise PayloadError(f"field {name!r} must be a list [x, y, theta]")
    parts = {"x": value[0], "y": value[1], "theta": value[2]}
    x = get_float(parts, "x", lo=-bound, hi=bound)
    y = get_float(parts, "y", lo=-bound, hi=bound)
    theta = get_float(parts, "theta", lo=-bound, hi=bound)
    return x, y, theta
