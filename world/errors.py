"""Errors raised by the world package, and reading the JSON files they guard."""

import json
from pathlib import Path
from typing import Any


class WorldError(Exception):
    """Base of every error the world raises on purpose."""


class ScenarioError(WorldError):
    """A scenario file or generated scenario is inconsistent (overlap, outside the arena, bad JSON)."""


class PayloadError(WorldError):
    """A message on the wire is malformed, oversized, wrongly typed or holds NaN/inf."""


class UnknownRobotError(WorldError):
    """A request names a robot id the world has no body for."""


class AuthError(WorldError):
    """A command carries a wrong robot secret or admin credential."""


class CheckpointError(WorldError):
    """A checkpoint file cannot be read or does not describe a world."""


def read_json_object(path: str | Path, what: str, error: type[WorldError]) -> dict[str, Any]:
    """A file holding one JSON object; anything else raises `error` naming `what` and the path."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise error(f"cannot read {what} {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise error(f"{what} {path} must hold a JSON object")
    return data
