"""Fixtures of the viewer tests: the robot fixtures of tests/robotics, and an artifacts dir."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.robotics.conftest import robot_factory

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"


@pytest.fixture
def artifacts() -> Path:
    """tests/artifacts/ (gitignored): screenshots and videos a test run leaves for people."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


__all__ = ["artifacts", "robot_factory"]
