"""The pinhole camera renderer: geometry (row gives distance), occlusion, shading, noise."""

from __future__ import annotations

import colorsys
import itertools
import math
from collections.abc import Sequence

import cv2
import numpy as np
import pytest

from world.camera import Scene, camera_pose, floor_row, render
from world.model import CUBE_RGB, FLOOR_RGB, WALL_RGB, CameraModel

CAM = CameraModel()
CUBE = 0.05
CAM_X = CAM.forward_offset_m
"""The robot sits at the origin facing +x, so its camera is at (CAM_X, 0)."""
BLUE_RGB = tuple(round(255 * v) for v in colorsys.hsv_to_rgb(210.0 / 360.0, 0.8, 0.9))


def make_scene(
    boxes: Sequence[Sequence[float]] = (),
    box_rgb: Sequence[Sequence[int]] = (),
    cylinders: Sequence[Sequence[float]] = (),
    cylinder_rgb: Sequence[Sequence[int]] = (),
) -> Scene:
    return Scene(
        np.array(boxes, dtype=float).reshape(-1, 6),
        np.array(box_rgb, dtype=np.uint8).reshape(-1, 3),
        np.array(cylinders, dtype=float).reshape(-1, 4),
        np.array(cylinder_rgb, dtype=np.uint8).reshape(-1, 3),
    )


def cube_ahead(forward: float, lateral: float = 0.0, theta: float = 0.0) -> list[float]:
    """A cube whose near face is `forward` metres ahead of the camera (for theta 0)."""
    return [CAM_X + forward + CUBE / 2, lateral, theta, CUBE / 2, CUBE / 2, CUBE]


def robot_ahead(forward: float, lateral: float = 0.0) -> list[float]:
    """A robot body (cylinder) whose centre is `forward` metres ahead of the camera."""
    return [CAM_X + forward, lateral, 0.06, 0.09]


def shot(scene: Scene) -> np.ndarray:
    return render(CAM, 0.0, 0.0, 0.0, scene)


def object_mask(scene: Scene) -> np.ndarray:
    """Pixels that differ from the empty arena, i.e. that show an object (noise-free)."""
    return np.any(shot(scene) != shot(make_scene()), axis=2)


def hsv(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2HSV)


def is_red(image: np.ndarray, tolerance: int = 5) -> np.ndarray:
    """OpenCV hue (0..180) within `tolerance` of red, with a real saturation."""
    h, s, _ = np.moveaxis(hsv(image).astype(int), 2, 0)
    return ((h <= tolerance) | (h >= 180 - tolerance)) & (s > 80)


def test_shape_dtype_and_empty_scene_is_plain_floor() -> None:
    image = shot(make_scene())
    assert image.shape == (CAM.height, CAM.width, 3)
    assert image.dtype == np.uint8
    bottom = image[-10:].astype(int)
    assert np.all(np.abs(bottom - np.array(FLOOR_RGB)) <= 12)
    assert not is_red(image).any()
    assert hsv(image)[..., 1].max() < 40, "the floor must have no meaningful hue"


def test_camera_pose_is_ahead_of_the_body_at_mount_height() -> None:
    cx, cy, cz = camera_pose(CAM, 1.0, 2.0, math.pi / 2)
    assert (cx, cy, cz) == pytest.approx((1.0, 2.0 + CAM.forward_offset_m, CAM.mount_height_m))


def test_floor_row_decreases_with_distance_and_is_past_the_bottom_when_close() -> None:
    rows = [floor_row(CAM, d) for d in (0.08, 0.15, 0.25, 0.4, 0.6, 0.8)]
    assert all(a > b for a, b in itertools.pairwise(rows))
    assert floor_row(CAM, 0.03) >= CAM.height
    assert floor_row(CAM, -1.0) == math.inf


def test_cube_bottom_edge_lands_on_the_row_floor_row_predicts() -> None:
    bottoms, sizes = [], []
    for forward in (0.15, 0.25, 0.4, 0.6):
        mask = object_mask(make_scene([cube_ahead(forward)], [CUBE_RGB]))
        rows = np.nonzero(mask.any(axis=1))[0]
        bottom = int(rows.max())
        # Pixel r is drawn if its centre r + 0.5 is above the edge.
        assert abs(bottom + 0.5 - floor_row(CAM, forward)) <= 1.0, forward
        bottoms.append(bottom)
        sizes.append(int(mask.sum()))
    assert bottoms == sorted(bottoms, reverse=True) and len(set(bottoms)) == 4
    assert sizes == sorted(sizes, reverse=True) and len(set(sizes)) == 4


@pytest.mark.parametrize(("lateral", "left_half"), [(0.1, True), (-0.1, False)])
def test_cube_side_maps_to_image_half(lateral: float, left_half: bool) -> None:
    mask = object_mask(make_scene([cube_ahead(0.3, lateral)], [CUBE_RGB]))
    cols = np.nonzero(mask.any(axis=0))[0]
    assert cols.size > 0
    if left_half:
        assert cols.max() < CAM.width // 2
    else:
        assert cols.min() >= CAM.width // 2


def test_near_robot_occludes_far_cube() -> None:
    cube_only = make_scene([cube_ahead(0.4)], [CUBE_RGB])
    assert is_red(shot(cube_only)).sum() > 20
    both = make_scene([cube_ahead(0.4)], [CUBE_RGB], [robot_ahead(0.2)], [BLUE_RGB])
    image = shot(both)
    assert not is_red(image).any()
    assert object_mask(both).sum() > 200


def test_close_wall_fills_the_upper_image_and_meets_the_floor_at_its_row() -> None:
    distance = 0.1
    wall = [CAM_X + distance + 0.01, 0.0, 0.0, 0.01, 1.0, 0.15]
    image = shot(make_scene([wall], [WALL_RGB])).astype(float)
    edge = floor_row(CAM, distance)
    upper = image[: int(edge) - 1]
    ratio = upper / np.array(WALL_RGB)
    assert np.all((ratio > 0.74) & (ratio < 1.01))
    assert np.all(np.ptp(ratio, axis=2) < 0.02), "wall shading must be a pure brightness scale"
    lower = image[int(edge) + 1 :]
    assert lower.size > 0 and np.all(np.abs(lower - np.array(FLOOR_RGB)) <= 12)


def test_rays_that_hit_nothing_see_the_sky() -> None:
    level = CameraModel(tilt_down_deg=0.0)
    scene = make_scene()
    image = render(level, 0.0, 0.0, 0.0, scene)
    assert np.all(image[: level.height // 2 - 1] == np.array(scene.sky_rgb))
    assert not np.any(np.all(image[level.height // 2 + 1 :] == np.array(scene.sky_rgb), axis=2))


def test_image_depends_only_on_the_scene_relative_to_the_robot() -> None:
    x, y, theta = 0.7, -0.3, 2.0
    c, s = math.cos(theta), math.sin(theta)

    def place(forward: float, lateral: float) -> tuple[float, float]:
        return x + c * forward - s * lateral, y + s * forward + c * lateral

    cube_xy = place(CAM_X + 0.3 + CUBE / 2, 0.05)
    robot_xy = place(CAM_X + 0.5, -0.15)
    moved = make_scene(
        [[*cube_xy, theta + 0.3, CUBE / 2, CUBE / 2, CUBE]],
        [CUBE_RGB],
        [[*robot_xy, 0.06, 0.09]],
        [BLUE_RGB],
    )
    here = make_scene(
        [[CAM_X + 0.3 + CUBE / 2, 0.05, 0.3, CUBE / 2, CUBE / 2, CUBE]],
        [CUBE_RGB],
        [robot_ahead(0.5, -0.15)],
        [BLUE_RGB],
    )
    a = render(CAM, x, y, theta, moved).astype(int)
    b = shot(here).astype(int)
    assert np.mean(np.any(a != b, axis=2)) < 0.01


def test_low_robot_shows_its_top_disc_brightest_and_within_its_footprint() -> None:
    low_robot = [CAM_X + 0.25, 0.0, 0.06, 0.03]
    image = shot(make_scene(cylinders=[low_robot], cylinder_rgb=[BLUE_RGB]))
    mask = object_mask(make_scene(cylinders=[low_robot], cylinder_rgb=[BLUE_RGB]))
    top = np.all(image == np.array(BLUE_RGB, dtype=np.uint8), axis=2)
    assert top.sum() > 50, "a top face gets full brightness"
    assert np.all(image[mask].max(axis=1) <= max(BLUE_RGB))
    square = [CAM_X + 0.25, 0.0, 0.0, 0.06, 0.06, 0.03]
    square_mask = object_mask(make_scene([square], [BLUE_RGB]))
    assert mask.any(axis=0).sum() <= square_mask.any(axis=0).sum()
    assert mask.sum() < square_mask.sum()


@pytest.mark.parametrize(
    "body_height", [0.06, CAM.mount_height_m - 0.01, CAM.mount_height_m + 0.02]
)
def test_camera_never_sees_its_own_body(body_height: float) -> None:
    own_body = [0.0, 0.0, 0.06, body_height]
    assert np.array_equal(
        shot(make_scene(cylinders=[own_body], cylinder_rgb=[BLUE_RGB])), shot(make_scene())
    )


def test_noise_is_seeded_and_sized() -> None:
    scene = make_scene([cube_ahead(0.25)], [CUBE_RGB], [robot_ahead(0.5, 0.1)], [BLUE_RGB])
    clean = shot(scene)
    assert np.array_equal(clean, shot(scene))
    first = render(CAM, 0, 0, 0, scene, 4.0, np.random.default_rng(7))
    again = render(CAM, 0, 0, 0, scene, 4.0, np.random.default_rng(7))
    other = render(CAM, 0, 0, 0, scene, 4.0, np.random.default_rng(8))
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)
    assert 3.5 < np.std(first.astype(float) - clean) < 4.5
    with pytest.raises(ValueError):
        render(CAM, 0, 0, 0, scene, 4.0)
    with pytest.raises(ValueError):
        render(CAM, 0, 0, 0, scene, -1.0, np.random.default_rng(0))


def test_shading_keeps_the_cube_red_and_the_robot_off_red() -> None:
    cube_scene = make_scene([cube_ahead(0.2, theta=0.6)], [CUBE_RGB])
    mask = object_mask(cube_scene)
    for image, tolerance in (
        (shot(cube_scene), 3),
        (render(CAM, 0, 0, 0, cube_scene, 4.0, np.random.default_rng(1)), 8),
    ):
        assert is_red(image, tolerance)[mask].all()
    values = hsv(shot(cube_scene))[..., 2][mask]
    assert len(np.unique(values)) >= 3, "top and two side faces should be shaded differently"

    robot_scene = make_scene(cylinders=[robot_ahead(0.25)], cylinder_rgb=[BLUE_RGB])
    robot_mask = object_mask(robot_scene)
    hues = hsv(shot(robot_scene))[..., 0][robot_mask].astype(int)
    assert robot_mask.sum() > 100
    assert np.all(np.abs(hues - 105) <= 3)
    assert not is_red(shot(robot_scene), 20).any()


def test_scene_rejects_mismatched_arrays() -> None:
    with pytest.raises(ValueError):
        Scene(
            np.zeros((2, 6)),
            np.zeros((1, 3), dtype=np.uint8),
            np.zeros((0, 4)),
            np.zeros((0, 3), dtype=np.uint8),
        )
