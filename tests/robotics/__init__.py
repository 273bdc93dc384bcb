"""Tests of the robot runtime (robotics/): devices, Timer, radio, lifecycle, CLI, UI keys."""
