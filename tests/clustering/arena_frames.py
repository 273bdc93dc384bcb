"""Camera frames of robots in generated arenas, for the vision equivalence test and benchmark."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

from world import scenario
from world.model import NoiseModel
from world.sim import Simulation

ROBOTS = 6


def arena_frames(seed: int, noise: bool, count: int) -> Iterator[npt.NDArray[np.uint8]]:
    """Frames of robots in a generated 2x2 m arena of 30 cubes: half from random poses, half
    from near a cube and turned a little off it, where cubes show whole, cut by the edge of
    the view, or several at once."""
    arena = scenario.generate(2.0, 2.0, 30, seed, 0.05)
    sim = Simulation(arena if noise else arena.with_noise(NoiseModel.off()))
    for rid in range(1, ROBOTS + 1):
        sim.spawn(rid)
    cubes = sim.arena.cube_poses()
    rng = np.random.default_rng(seed)
    for k in range(count):
        rid = 1 + k % ROBOTS
        if k % 2:
            x, y = rng.uniform(0.1, 1.9), rng.uniform(0.1, 1.9)
            theta = rng.uniform(-math.pi, math.pi)
        else:
            cube = cubes[int(rng.integers(len(cubes)))]
            away, dist = rng.uniform(-math.pi, math.pi), rng.uniform(0.12, 0.7)
            x = min(max(cube.x + dist * math.cos(away), 0.07), 1.93)
            y = min(max(cube.y + dist * math.sin(away), 0.07), 1.93)
            theta = away + math.pi + rng.uniform(-0.6, 0.6)
        body = sim.arena.robots[rid].body
        body.position, body.angle = (float(x), float(y)), float(theta)
        yield sim.camera_frame(rid)
