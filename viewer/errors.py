"""Errors of the viewer package."""

from world.errors import PayloadError


class ViewerError(Exception):
    """Base of every error the viewer raises on purpose."""


class RecordingError(ViewerError):
    """A recording file cannot be read or written, or holds no ground truth."""


class BadRequest(ViewerError):
    """A browser sent a message the viewer does not accept (size, type, range, rate)."""


__all__ = ["BadRequest", "PayloadError", "RecordingError", "ViewerError"]
