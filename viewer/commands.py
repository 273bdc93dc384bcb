"""What a page may ask of the viewer, validated before anything is done with it.

A page is any browser that reaches the viewer's port, so every message is bounded in
size, must be a JSON object with a known `op`, and has its fields type- and range-checked
(world.protocol's getters).  Anything else raises `BadRequest` and is answered with an error.
"""

from __future__ import annotations

from dataclasses import dataclass

from viewer.errors import BadRequest
from world.errors import PayloadError
from world.protocol import MAX_ROBOT_ID, get_float, get_int, get_str, loads

MAX_COMMAND_BYTES = 1024
OPS = ("key", "pause", "resume", "speed", "seek")
"""key: press robot `id`'s key 1..4; pause/resume/speed: the world (live) or the playback
(replay); seek: jump the playback to simulated time `t`."""
SPEED_RANGE = (0.01, 1000.0)
"""The world's admin `speed` range; the playback rate uses the same."""


@dataclass(frozen=True)
class Command:
    op: str
    robot_id: int | None = None
    key: int | None = None
    value: float | None = None
    """The speed factor (speed) or the simulated time (seek)."""


def parse_command(text: str) -> Command:
    raw = text.encode("utf-8", "surrogatepass")
    try:
        msg = loads(raw, MAX_COMMAND_BYTES)
        op = get_str(msg, "op", max_len=16, choices=OPS)
        if op == "key":
            return Command(
                op,
                robot_id=get_int(msg, "id", lo=0, hi=MAX_ROBOT_ID),
                key=get_int(msg, "key", lo=1, hi=4),
            )
        if op == "speed":
            return Command(op, value=get_float(msg, "speed", lo=SPEED_RANGE[0], hi=SPEED_RANGE[1]))
        if op == "seek":
            return Command(op, value=get_float(msg, "t", lo=0.0, hi=1e12))
        return Command(op)
    except PayloadError as exc:
        raise BadRequest(str(exc)) from exc
