"""The clustering tests drive in-process robots and robot processes as the runtime tests do."""

from tests.robotics.conftest import launcher, robot_factory

__all__ = ["launcher", "robot_factory"]
