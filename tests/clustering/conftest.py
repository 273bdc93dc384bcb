"""The clustering tests drive in-process robots as the runtime tests do."""

from tests.robotics.conftest import robot_factory

__all__ = ["robot_factory"]
