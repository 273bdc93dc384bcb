"""Errors of the chaos harness: bad input is reported, never a crash."""

from __future__ import annotations


class ChaosError(Exception):
    """Base of every harness error."""


class ScheduleError(ChaosError):
    """A fault schedule (file or flags) that cannot be run."""


class NetnsError(ChaosError):
    """Network namespaces could not be set up or changed (needs root and `ip`)."""
