"""Errors raised by the world package."""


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
