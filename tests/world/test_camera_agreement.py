"""The rasterizing camera (world/camera.py) against the ray caster it must agree with
(tests/world/camera_reference.py), noise off.

A few hundred seeded frames: cameras at random poses in generated 2x2 m arenas of 30 cubes
with six robots about, each robot's own view through `Simulation.camera_frame`, and targeted
cases where a rasterizer goes wrong first: cubes near and far, cut by the image's sides and
bottom, robots near and far, walls close up, corners, an inner wall with cubes by its ends,
long walls without an arena, and a camera above the walls.  Both the pixels and what the
robots read off them (the cube detector and `robots_seen`) must agree.

    pytest tests/world/test_camera_agreement.py -s     # prints the agreement figures
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from clustering.bodies import robots_seen
from clustering.vision import default_tables, detect_cube
from robotics.imagefilter import ImageFilter
from tests.world import camera_reference
from world import camera
from world.model import (
    CUBE_RGB,
    WALL_RGB,
    CameraModel,
    NoiseModel,
    Pose,
    RobotModel,
    Scenario,
    Wall,
)
from world.scenario import generate
from world.sim import Simulation

CAM = RobotModel().camera
HIGH_CAM = CameraModel(mount_height_m=0.2, tilt_down_deg=35.0)
"""Above the 0.15 m walls, so that their tops are in view."""
OFF = NoiseModel.off()
TABLES = default_tables()
FILTER = ImageFilter()
ARENA_SEEDS = (0, 1, 2, 3)
POSES_PER_ARENA = 60

EXACT_SHARE = 0.9999
"""Least share of all pixels that must be identical.  Measured: 0.999998 (4 of the 429 frames
differ, each in one pixel of a robot body by one level: the rasterizer casts bodies in the
robot's frame, which rounds differently in float32)."""
TOLERANCE = 2
CLOSE_SHARE = 0.99999
"""Least share of pixels within TOLERANCE levels in every channel.  Measured: 1.0."""
MAX_FRAME_DIFF_PX = 3
"""No frame may differ in more pixels than this.  Measured: 1."""
ALLOWED_DETECTION_MISMATCHES = 0
"""Frames on which the cube detector or robots_seen may read differently.  Measured: 0."""


@dataclass(frozen=True)
class Case:
    name: str
    camera: CameraModel
    scene: camera.Scene
    pose: tuple[float, float, float]


def world(
    cubes: tuple[Pose, ...] = (),
    robots: dict[int, Pose] | None = None,
    walls: tuple[Wall, ...] = (),
    inert: tuple[int, ...] = (),
) -> Simulation:
    sim = Simulation(Scenario(cubes=cubes, walls=walls, robot_starts=robots or {}, noise=OFF))
    for rid in robots or {}:
        sim.spawn(rid)
    for rid in inert:
        sim.make_inert(rid)
    return sim


def ahead(x: float, y: float, theta: float, forward: float, left: float) -> tuple[float, float]:
    """The point `forward`, `left` of a camera on a robot at (x, y, theta)."""
    c, s = math.cos(theta), math.sin(theta)
    forward += CAM.forward_offset_m
    return x + c * forward - s * left, y + s * forward + c * left


def arena_cases() -> Iterator[Case]:
    for seed in ARENA_SEEDS:
        sim = Simulation(generate(2.0, 2.0, 30, seed, 0.05, OFF))
        for rid in range(1, 7):
            sim.spawn(rid)
        scene = sim.scene()
        rng = np.random.default_rng(seed)
        for k in range(POSES_PER_ARENA):
            pose = (
                rng.uniform(0.07, 1.93),
                rng.uniform(0.07, 1.93),
                rng.uniform(-math.pi, math.pi),
            )
            yield Case(f"arena {seed} pose {k}", CAM, scene, pose)
        for rid in sim.robots:
            p = sim.arena.robot_pose(rid)
            yield Case(f"arena {seed} robot {rid}", CAM, sim.scene(), (p.x, p.y, p.theta))


def cube_cases() -> Iterator[Case]:
    x, y, theta = 0.4, 1.0, 0.0
    for forward in (0.0, 0.02, 0.05, 0.08, 0.12, 0.2, 0.35, 0.6, 0.9, 1.3):
        for left in (-0.1, 0.0, 0.07):
            for turn in (0.0, 0.4):
                cube = Pose(*ahead(x, y, theta, forward + 0.025, left), turn)
                scene = world(cubes=(cube,)).scene()
                yield Case(
                    f"cube {forward} ahead, {left} left, turned {turn}", CAM, scene, (x, y, theta)
                )
    # Cut by the left and right edges of the image, and a row of cubes across the view.
    for forward in (0.15, 0.3, 0.6):
        edge = (forward + CAM.forward_offset_m) * math.tan(math.radians(CAM.hfov_deg / 2.0))
        for side in (-1.0, 1.0):
            for inset in (-0.02, 0.0, 0.015):
                cube = Pose(*ahead(x, y, theta, forward, side * (edge - inset)), 0.3)
                scene = world(cubes=(cube,)).scene()
                yield Case(f"cube cut by the side {side} at {forward}", CAM, scene, (x, y, theta))
    row = tuple(
        Pose(*ahead(x, y, theta, 0.3, left), 0.2 * k)
        for k, left in enumerate((-0.16, -0.08, 0.0, 0.08))
    )
    yield Case("a row of cubes", CAM, world(cubes=row).scene(), (x, y, theta))
    # Cubes behind one another and touching, as in a cluster.
    cluster = tuple(
        Pose(*ahead(x, y, theta, forward, left), turn)
        for forward, left, turn in (
            (0.25, 0.0, 0.0),
            (0.31, 0.03, 0.5),
            (0.37, -0.02, 1.0),
            (0.31, -0.055, 0.0),
        )
    )
    yield Case("a cluster of cubes", CAM, world(cubes=cluster).scene(), (x, y, theta))


def robot_cases() -> Iterator[Case]:
    x, y, theta = 0.4, 1.0, 0.3
    for distance in (0.121, 0.15, 0.25, 0.5, 1.0):
        for left in (-0.1, 0.0, 0.15):
            others = {
                1: Pose(x, y, theta),
                2: Pose(*ahead(x, y, theta, distance - 0.04, left), 1.0),
            }
            for inert in ((), (2,)):
                scene = world(robots=others, inert=inert).scene()
                yield Case(
                    f"robot {distance} ahead, {left} left, inert {inert}", CAM, scene, (x, y, theta)
                )
    crowd = {
        1: Pose(x, y, theta),
        2: Pose(*ahead(x, y, theta, 0.2, 0.05), 0.0),
        3: Pose(*ahead(x, y, theta, 0.35, -0.05), 0.0),
        4: Pose(*ahead(x, y, theta, 0.3, 0.2), 0.0),
    }
    cubes = (Pose(*ahead(x, y, theta, 0.27, -0.03), 0.2), Pose(*ahead(x, y, theta, 0.5, 0.0), 0.7))
    scene = world(cubes=cubes, robots=crowd).scene()
    yield Case("robots and cubes among one another", CAM, scene, (x, y, theta))


def wall_cases() -> Iterator[Case]:
    cubes = (Pose(1.0, 1.9, 0.3), Pose(0.1, 1.0, 0.0), Pose(1.87, 0.13, 0.5))
    scene = world(cubes=cubes).scene()
    for gap in (0.02, 0.04, 0.08, 0.15, 0.4):
        for turn in (-60.0, -25.0, 0.0, 30.0, 75.0, 90.0):
            theta = math.radians(90.0 + turn)
            x, y = 1.0, 2.0 - gap - CAM.forward_offset_m * math.sin(theta)
            yield Case(f"top wall {gap} away, {turn} off its normal", CAM, scene, (x, y, theta))
    for x, y, heading in (
        (0.08, 0.08, -135.0),
        (0.1, 0.15, -100.0),
        (1.9, 1.9, 45.0),
        (1.9, 0.1, 0.0),
        (0.15, 1.85, 160.0),
    ):
        yield Case(
            f"corner at ({x}, {y}) facing {heading}", CAM, scene, (x, y, math.radians(heading))
        )


def inner_wall_cases() -> Iterator[Case]:
    wall = Wall(1.0, 0.4, 1.0, 1.6)
    cubes = (
        Pose(1.05, 1.55, 0.2),
        Pose(0.95, 1.58, 0.0),
        Pose(1.2, 1.0, 0.6),
        Pose(0.93, 0.45, 0.3),
        Pose(1.06, 0.9, 0.0),
        Pose(1.5, 1.45, 0.1),
    )
    robots = {1: Pose(0.7, 1.2, 0.0), 2: Pose(1.2, 1.7, 0.0)}
    sim = world(cubes=cubes, robots=robots, walls=(wall,))
    scene = sim.scene()
    for pose in (
        (0.9, 0.2, math.radians(88.0)),
        (1.1, 0.25, math.radians(95.0)),
        (0.9, 0.3, math.radians(80.0)),
        (0.5, 1.0, 0.0),
        (0.6, 0.5, math.radians(40.0)),
        (1.6, 1.0, math.pi),
        (1.5, 0.3, math.radians(120.0)),
        (1.0, 1.8, -math.pi / 2),
        (0.96, 0.2, math.radians(91.0)),
    ):
        yield Case(f"inner wall from {pose}", CAM, scene, pose)


def boxes_only_cases() -> Iterator[Case]:
    """Long walls as boxes, without an arena border (as tests/world/test_camera.py builds).

    The walls do not cross: boxes that pass into one another cannot be drawn in any order that
    matches the ray caster where one is inside the other."""
    boxes = [
        (CAM.forward_offset_m + 0.11, 0.0, 0.0, 0.01, 1.0, 0.15),
        (0.9, 0.8, 0.3, 0.6, 0.01, 0.15),
        (0.1, 0.45, 0.0, 0.025, 0.025, 0.05),
        (0.4, 0.4, 0.5, 0.025, 0.025, 0.05),
        (1.1, -0.3, 0.0, 0.025, 0.025, 0.05),
    ]
    rgb = [WALL_RGB, WALL_RGB, CUBE_RGB, CUBE_RGB, CUBE_RGB]
    cylinders = [(0.5, -0.2, 0.06, 0.08), (0.0, 0.0, 0.06, 0.08)]
    scene = camera.Scene(
        np.array(boxes),
        np.array(rgb, dtype=np.uint8),
        np.array(cylinders),
        np.array([(60, 200, 90), (90, 90, 200)], dtype=np.uint8),
    )
    for theta in (0.0, 0.5, 1.2, 1.6, -0.4, math.pi):
        yield Case(f"boxes only, heading {theta}", CAM, scene, (0.0, 0.0, theta))


def high_camera_cases() -> Iterator[Case]:
    sim = Simulation(generate(2.0, 2.0, 30, 5, 0.05, OFF))
    sim.spawn(1)
    scene = sim.scene()
    for k, pose in enumerate(((0.3, 0.3, 0.5), (1.0, 1.0, 2.0), (1.8, 0.4, -0.3), (0.2, 1.7, 2.6))):
        yield Case(f"camera above the walls {k}", HIGH_CAM, scene, pose)


def all_cases() -> list[Case]:
    return [
        *arena_cases(),
        *cube_cases(),
        *robot_cases(),
        *wall_cases(),
        *inner_wall_cases(),
        *boxes_only_cases(),
        *high_camera_cases(),
    ]


@dataclass(frozen=True)
class Frames:
    case: Case
    new: np.ndarray
    reference: np.ndarray


@cache
def rendered() -> list[Frames]:
    out = []
    for case in all_cases():
        cam, scene, pose = case.camera, case.scene, case.pose
        out.append(
            Frames(
                case,
                camera.render(cam, *pose, scene),
                camera_reference.render(cam, *pose, camera_reference.with_border_boxes(scene)),
            )
        )
    return out


def test_the_cases_are_a_few_hundred() -> None:
    assert len(rendered()) >= 300


def test_pixels_agree() -> None:
    frames = rendered()
    diff = np.stack(
        [np.abs(f.new.astype(int) - f.reference.astype(int)).max(axis=2) for f in frames]
    )
    exact = float(np.mean(diff == 0))
    close = float(np.mean(diff <= TOLERANCE))
    per_frame = (diff > 0).sum(axis=(1, 2))
    print(
        f"\n{len(frames)} frames: {exact:.6%} of pixels identical, {close:.6%} within "
        f"{TOLERANCE} levels, {int((per_frame > 0).sum())} frames differ, at most in "
        f"{int(per_frame.max())} pixels, by at most {int(diff.max())} levels"
    )
    worst = [
        (frames[i].case.name, int(per_frame[i])) for i in np.argsort(-per_frame)[:5] if per_frame[i]
    ]
    assert exact >= EXACT_SHARE, worst
    assert close >= CLOSE_SHARE, worst
    assert per_frame.max() <= MAX_FRAME_DIFF_PX, worst


def test_what_the_robots_read_agrees() -> None:
    frames = rendered()
    mismatches = []
    for f in frames:
        new, ref = detect_cube(f.new, TABLES, FILTER), detect_cube(f.reference, TABLES, FILTER)
        if new != ref:
            mismatches.append(f"{f.case.name}: cube {new} != {ref}")
        new_bodies, ref_bodies = (
            robots_seen(f.new, TABLES, FILTER),
            robots_seen(f.reference, TABLES, FILTER),
        )
        if not np.array_equal(new_bodies, ref_bodies):
            mismatches.append(
                f"{f.case.name}: robots {new_bodies.tolist()} != {ref_bodies.tolist()}"
            )
    cubes = sum(detect_cube(f.reference, TABLES, FILTER) is not None for f in frames)
    bodies = sum(len(robots_seen(f.reference, TABLES, FILTER)) > 0 for f in frames)
    print(
        f"\n{len(frames)} frames ({cubes} with a cube detected, {bodies} with robots seen): "
        f"{len(frames) - len(mismatches)} read the same"
    )
    assert len(mismatches) <= ALLOWED_DETECTION_MISMATCHES, "\n".join(mismatches)


@pytest.mark.parametrize("sigma", [4.0])
def test_noise_leaves_the_agreement_to_the_noise(sigma: float) -> None:
    """With noise on, the frames differ from the noiseless ones by noise of the given size."""
    case = all_cases()[0]
    clean = camera.render(case.camera, *case.pose, case.scene)
    noisy = camera.render(case.camera, *case.pose, case.scene, sigma, np.random.default_rng(3))
    assert abs(float(np.std(noisy.astype(float) - clean)) - sigma) < 0.5
