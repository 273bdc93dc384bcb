"""`benchmarks/wall_cubes.py`: how cubes near a wall were moved towards it, and by whom."""

from __future__ import annotations

import math
from typing import Any

from tests.helpers import benchmark_script
from viewer.recording import Recording

script = benchmark_script("wall_cubes")


def truth(robot: tuple[float, float, float], cube: tuple[float, float]) -> dict[str, Any]:
    return {
        "arena": {"width": 2.0, "height": 2.0},
        "cube_size": 0.05,
        "robots": [{"id": 4, "pose": list(robot), "odometry": [0, 0, 0], "status": "alive"}],
        "cubes": [[cube[0], cube[1], 0.0]],
    }


def test_a_robot_backing_into_a_cube_near_a_wall_is_counted_as_backing() -> None:
    """Facing away from the right wall (heading pi), the robot backs 5 cm towards it and its
    back pushes the cube 5 cm nearer the wall; then it drives away, and the cube stays."""
    rec = Recording()
    rec.truths = [
        (1.0, truth((1.70, 1.0, math.pi), (1.80, 1.0))),
        (1.2, truth((1.75, 1.0, math.pi), (1.85, 1.0))),
        (1.4, truth((1.70, 1.0, math.pi), (1.85, 1.0))),
    ]
    rec.statuses = {4: [(0.5, {"id": 4, "behavior": "Avoider"})]}
    moved = script.moves_to_walls(rec)
    assert list(moved) == [("Avoider", "backing", "behind")]
    assert abs(moved[("Avoider", "backing", "behind")] - 0.05) < 1e-9


def test_a_push_away_from_the_wall_and_far_cubes_are_not_counted() -> None:
    rec = Recording()
    rec.truths = [
        (1.0, truth((1.90, 1.0, math.pi), (1.80, 1.0))),  # pushing the cube off the wall
        (1.2, truth((1.85, 1.0, math.pi), (1.75, 1.0))),
        (1.4, truth((0.50, 1.0, math.pi), (1.00, 1.0))),  # far from every wall
        (1.6, truth((0.45, 1.0, math.pi), (1.05, 1.0))),
    ]
    assert script.moves_to_walls(rec) == {}
