"""Scenario construction: seeded cube placement, scenario files, robot start poses."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from world.errors import ScenarioError, read_json_object
from world.model import NoiseModel, Pose, RobotModel, Scenario

MAX_PLACEMENT_TRIES = 200_000
DEFAULT_WALL_MARGIN_M = 0.15
"""One robot length (EyeBot diameter plus a little): see `generate`."""
DEFAULT_CORNER_MARGIN_M = 0.20
"""No cube is placed this near two walls at once: see `generate`.  It equals the room a
Pusher needs behind a cube for its go-round (`clustering.walls.ROOM_M`); the world knows
no behaviour, so a test keeps the two equal."""


def generate(
    width: float = 2.0,
    height: float = 2.0,
    cubes: int = 30,
    seed: int = 0,
    cube_size: float = 0.05,
    noise: NoiseModel | None = None,
    wall_margin: float = DEFAULT_WALL_MARGIN_M,
    corner_margin: float = DEFAULT_CORNER_MARGIN_M,
) -> Scenario:
    """Place `cubes` cubes uniformly at random without overlap, `wall_margin` off the walls
    and not within `corner_margin` of two walls at once.

    A robot pushes a cube only from behind, so it can never bring back one lying closer to a
    wall than its own diameter (thesis chapter 8: "the robots have trouble to cluster cubes
    that are close to walls").  The default margin, one robot length, scatters the cubes
    where a pusher can reach every side of them; `wall_margin=0` gives the thesis' hardest
    case, cubes touching the walls (the cube's own half diagonal is always kept, so a
    rotated cube still fits inside).  One robot length off each of two walls is not enough
    in a corner: a robot passing between the cube and either wall would touch one of them,
    so it cannot get behind the cube, and the cube is never fetched (docs/decisions.md,
    "Cubes are placed a robot length off the walls").
    `corner_margin=0` allows such cubes.
    """
    if cubes < 0:
        raise ScenarioError("the number of cubes cannot be negative")
    for name, margin in (("wall", wall_margin), ("corner", corner_margin)):
        if not (math.isfinite(margin) and margin >= 0):
            raise ScenarioError(f"the {name} margin must be a non-negative distance, not {margin}")
    rng = np.random.default_rng(seed)
    half_diag = max(cube_size * math.sqrt(2) / 2, wall_margin)
    if width <= 2 * half_diag or height <= 2 * half_diag:
        raise ScenarioError(
            f"arena {width}x{height} m is too small for a cube {half_diag} m off the walls"
        )
    if max(width, height) < 2 * corner_margin:
        raise ScenarioError(
            f"arena {width}x{height} m has no place {corner_margin} m off two walls; "
            "lower the corner margin"
        )
    placed: list[Pose] = []
    min_gap = cube_size * math.sqrt(2)
    tries = 0
    while len(placed) < cubes:
        tries += 1
        if tries > MAX_PLACEMENT_TRIES:
            raise ScenarioError(f"cannot place {cubes} cubes without overlap in {width}x{height} m")
        x = float(rng.uniform(half_diag, width - half_diag))
        y = float(rng.uniform(half_diag, height - half_diag))
        cornered = min(x, width - x) < corner_margin and min(y, height - y) < corner_margin
        if not cornered and all(math.hypot(x - p.x, y - p.y) >= min_gap for p in placed):
            placed.append(Pose(x, y, float(rng.uniform(-math.pi, math.pi))))
    return Scenario(
        width=width,
        height=height,
        cube_size=cube_size,
        cubes=tuple(placed),
        noise=noise or NoiseModel(),
        seed=seed,
    )


def load(path: str | Path) -> Scenario:
    """Read a scenario file (JSON; format in docs/protocol.md, section 'Scenario files')."""
    return Scenario.from_json(read_json_object(path, "scenario", ScenarioError))


def free_pose(
    scenario_width: float,
    scenario_height: float,
    occupied: list[tuple[float, float, float]],
    robot: RobotModel,
    rng: np.random.Generator,
    fits: Callable[[Pose], bool] | None = None,
) -> Pose:
    """A random pose whose body overlaps nothing in `occupied` ((x, y, radius) circles)
    and, if given, passes `fits` (the exact check against the arena's bodies and walls)."""
    margin = robot.radius_m + 0.02
    for _ in range(10_000):
        x = float(rng.uniform(margin, scenario_width - margin))
        y = float(rng.uniform(margin, scenario_height - margin))
        if all(math.hypot(x - ox, y - oy) >= robot.radius_m + r + 0.02 for ox, oy, r in occupied):
            pose = Pose(x, y, float(rng.uniform(-math.pi, math.pi)))
            if fits is None or fits(pose):
                return pose
    raise ScenarioError("no free pose left in the arena for another robot")
