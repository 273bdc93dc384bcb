"""What the world measured for one robot at a lockstep tick, sent with the tick itself.

SIR polls the drive state, the PSDs and the compass every round (thesis 6.2.1), so in
lockstep the world takes these readings when it starts a round and sends them in the
robot's tick (docs/protocol.md, "Tick").  Within one round no physics step happens, so
they stay true until the next tick, except for what a drive command changes, which its
reply carries.  A device reads them here instead of asking the world again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from world.errors import PayloadError
from world.protocol import get_float, number

BIG = 1e6
"""Bound on every number of a sensed state; the world's are metres, radians and m/s."""


@dataclass(frozen=True)
class DriveFields:
    """The drive part of a reading, in the wire's SI units (docs/protocol.md, Drive)."""

    t: float
    done: bool
    remaining: float
    stalled: bool
    pose: tuple[float, float, float]


@dataclass(frozen=True)
class Sensed:
    drive: DriveFields
    psd: tuple[float, float, float]
    """front, left, right in metres."""
    compass: float
    """Radians, world-fixed."""

    @property
    def t(self) -> float:
        return self.drive.t

    def with_drive(self, drive: DriveFields) -> Sensed:
        return replace(self, drive=drive)


def parse_drive(obj: Any) -> DriveFields:
    """A drive state object as the world sends it (drive reply, sensor `state`, tick)."""
    if not isinstance(obj, dict):
        raise PayloadError("a drive state must be a JSON object")
    pose = obj.get("pose")
    if not isinstance(pose, list) or len(pose) != 3:
        raise PayloadError("field 'pose' must be a list [x, y, theta]")
    x, y, th = (number(v, "pose", lo=-BIG, hi=BIG) for v in pose)
    return DriveFields(
        get_float(obj, "t", lo=0.0, hi=1e12),
        _flag(obj, "done"),
        get_float(obj, "remaining", lo=0.0, hi=BIG),
        _flag(obj, "stalled"),
        (x, y, th),
    )


def parse_sensed(obj: Any) -> Sensed:
    """The `state` of a tick or of the sensor `state`: drive state, `psd` and `compass`."""
    drive = parse_drive(obj)
    psd = obj.get("psd")
    if not isinstance(psd, dict):
        raise PayloadError("field 'psd' must be an object")
    front, left, right = (get_float(psd, k, lo=0.0, hi=BIG) for k in ("front", "left", "right"))
    return Sensed(drive, (front, left, right), get_float(obj, "compass", lo=-BIG, hi=BIG))


def _flag(obj: dict[str, Any], name: str) -> bool:
    value = obj.get(name)
    if not isinstance(value, bool):
        raise PayloadError(f"field {name!r} must be true or false")
    return value
