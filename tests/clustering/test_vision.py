"""Cube recognition (thesis 6.1.2, 6.2.1, 6.2.2) on frames rendered by the world's camera, and
the automatic calibration of its distance tables."""

from __future__ import annotations

import colorsys
import json
import math
from collections.abc import Sequence
from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np
import pytest

from clustering import calibration
from clustering.calibration import calibrate
from clustering.vision import DistanceTables, default_tables, density, detect_cube
from robotics.imagefilter import HUE_LEVELS, NO_HUE, ImageFilter
from world.camera import Scene, render
from world.model import (
    CUBE_RGB,
    FLOOR_RGB,
    ROBOT_HUES_DEG,
    WALL_RGB,
    Pose,
    RobotModel,
    Scenario,
    Wall,
    hue_rgb,
)
from world.sim import Simulation

CAM = RobotModel().camera
FILTER = ImageFilter()
CUBE = 0.05
HEADINGS = (-20.0, 0.0, 20.0)
FAR_M = (0.55, 0.64, 0.73, 0.86)
"""Beyond 0.5 m a row spans several centimetres; beyond 0.9 m over 10 (thesis 6.2.1)."""


@pytest.fixture(scope="module")
def tables() -> DistanceTables:
    return default_tables()


@pytest.fixture(scope="module")
def calibrated() -> DistanceTables:
    return calibrate()


def scene(
    cubes: Sequence[tuple[float, float, float]] = (),
    cylinders: Sequence[tuple[float, float, float, float]] = (),
    cylinder_rgb: Sequence[tuple[int, int, int]] = (),
) -> Scene:
    """Cubes as (x, y, theta) centres in the world frame; cylinders as (x, y, radius, height)."""
    boxes = [(x, y, t, CUBE / 2, CUBE / 2, CUBE) for x, y, t in cubes]
    return Scene(
        np.array(boxes, dtype=float).reshape(-1, 6),
        np.array([CUBE_RGB] * len(boxes), dtype=np.uint8).reshape(-1, 3),
        np.array(cylinders, dtype=float).reshape(-1, 4),
        np.array(cylinder_rgb, dtype=np.uint8).reshape(-1, 3),
    )


def shot(s: Scene, heading_deg: float = 0.0) -> np.ndarray:
    """What a robot at the origin sees after turning to `heading_deg`, without noise."""
    return render(CAM, 0.0, 0.0, math.radians(heading_deg), s)


def circular_gap(a: float, b: float, period: float) -> float:
    gap = abs(a - b) % period
    return min(gap, period - gap)


# hue conversion (6.1.2) ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("rgb", "level"),
    [((255, 0, 0), 0), ((0, 255, 0), 84), ((0, 0, 255), 168), ((255, 255, 0), 42), (CUBE_RGB, 0)],
)
def test_hue_of_pure_colours(rgb: tuple[int, int, int], level: int) -> None:
    assert circular_gap(FILTER.hue_of_rgb(*rgb), level, HUE_LEVELS) <= 1


@pytest.mark.parametrize(
    "rgb", [(128, 128, 128), (0, 0, 0), (255, 255, 255), (3, 0, 0), FLOOR_RGB, WALL_RGB]
)
def test_grey_dark_and_arena_surfaces_have_no_hue(rgb: tuple[int, int, int]) -> None:
    assert FILTER.hue_of_rgb(*rgb) == NO_HUE


def test_no_hue_is_rare_for_real_colours() -> None:
    """Chapter 8: every paint keeps its hue, even on a face in shadow (the renderer's 0.75)."""
    for hue_deg in (*ROBOT_HUES_DEG, 0.0, 300.0, 330.0):
        for value in (0.85, 0.85 * 0.75, 0.4):
            r, g, b = hue_rgb(hue_deg, 0.7, value)
            level = FILTER.hue_of_rgb(r, g, b)
            assert level != NO_HUE
            assert circular_gap(level * 360 / HUE_LEVELS, hue_deg, 360) < 3


def test_hue_agrees_with_opencv_on_saturated_colours() -> None:
    rng = np.random.default_rng(7)
    hsv = np.stack(
        [rng.uniform(0, 1, 500), rng.uniform(0.3, 1, 500), rng.uniform(0.3, 1, 500)], axis=1
    )
    rgb = np.array([colorsys.hsv_to_rgb(*c) for c in hsv]) * 255
    image = np.rint(rgb).astype(np.uint8).reshape(20, 25, 3)
    ours = FILTER.hue(image).astype(float) * 360 / HUE_LEVELS
    theirs = cv2.cvtColor(image, cv2.COLOR_RGB2HSV_FULL)[..., 0].astype(float) * 360 / 256
    gaps = np.minimum(np.abs(ours - theirs) % 360, 360 - np.abs(ours - theirs) % 360)
    assert gaps.max() < 2.0


def test_a_row_converts_alone_as_in_the_whole_frame() -> None:
    """Why detect_cube may convert the whole frame where the thesis converts the scanned row."""
    image = shot(scene([(0.4, 0.05, 0.3)]))
    hues = FILTER.hue(image)
    assert hues.shape == image.shape[:2] and hues.dtype == np.uint8
    for row in (0, 17, 59):
        np.testing.assert_array_equal(FILTER.hue(image[row : row + 1])[0], hues[row])


def test_hue_mask_is_circular_and_ignores_no_hue() -> None:
    hues = np.array([249, 250, 252, 0, 3, 4, 126, NO_HUE], dtype=np.uint8)
    mask = ImageFilter.hue_mask(hues, 0, 3)
    assert mask.tolist() == [False, True, True, True, True, False, False, False]
    assert ImageFilter.hue_mask(hues, 251, 2).tolist()[:4] == [True, True, True, True]


def test_filter_rejects_bad_settings_and_images() -> None:
    with pytest.raises(ValueError):
        ImageFilter(min_saturation=1.0)
    with pytest.raises(ValueError):
        FILTER.hue(np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(ValueError):
        ImageFilter.hue_mask(np.zeros(3, dtype=np.uint8), 253, 2)


# detection (6.2.1) -----------------------------------------------------------------------------
def view_offset(forward: float, fraction: float) -> float:
    """A lateral offset of `fraction` of the half-width of the view at the cube's near face."""
    return fraction * (forward - CUBE / 2 - CAM.forward_offset_m) * math.tan(math.radians(30))


@pytest.mark.parametrize("theta", [0.0, 0.6])
@pytest.mark.parametrize("fraction", [-0.6, 0.0, 0.6])
@pytest.mark.parametrize(
    ("forward", "tolerance"),
    [*((d, 0.02) for d in (0.17, 0.23, 0.31, 0.38, 0.47)), *((d, 0.05) for d in FAR_M)],
)
def test_detected_distance_and_side_match_truth(
    tables: DistanceTables, forward: float, tolerance: float, fraction: float, theta: float
) -> None:
    """The thesis reports 0.5 to 5 cm; here within 2 cm below 0.5 m and 5 cm out to 0.9 m."""
    left = view_offset(forward, fraction)
    sighting = detect_cube(shot(scene([(forward, left, theta)])), tables, FILTER)
    assert sighting is not None
    assert sighting.forward == pytest.approx(forward, abs=tolerance)
    assert sighting.left == pytest.approx(left, abs=0.02)
    if fraction:
        assert math.copysign(1.0, sighting.left) == math.copysign(1.0, left)
    assert sighting.start <= sighting.centre <= sighting.end
    assert sighting.end - sighting.start + 1 >= tables.min_cube_px[sighting.row]


@pytest.mark.parametrize("gap", [0.08, 0.095, 0.15])
def test_a_cube_in_front_of_a_wall_reads_at_its_true_distance(
    tables: DistanceTables, gap: float
) -> None:
    """Wall cubes are not misreadings: a cube `gap` from the border wall, seen with sensor
    noise from 0.2 and 0.3 m at up to 80 degrees off the wall's normal, reads within 2 cm
    (docs/decisions.md, "Where wall cubes come from")."""
    cube = (1.0, 2.0 - gap)
    sim = Simulation(Scenario(cubes=(Pose(cube[0], cube[1], 0.3),)))
    world = sim.scene()
    rng = np.random.default_rng(5)
    for dist in (0.20, 0.30):
        for off_normal in range(-80, 81, 20):
            a = math.radians(90 + off_normal)
            x, y = cube[0] - dist * math.cos(a), cube[1] - dist * math.sin(a)
            image = render(CAM, x, y, a, world, sim.noise.camera_sigma, rng)
            sighting = detect_cube(image, tables, FILTER)
            assert sighting is not None, (gap, dist, off_normal)
            read = math.hypot(sighting.forward, sighting.left)
            assert read == pytest.approx(dist, abs=0.02), (gap, dist, off_normal)


def test_detection_in_a_simulated_arena_with_noise(tables: DistanceTables) -> None:
    """Through Simulation.scene and camera noise, at a pose away from the origin."""
    robot = Pose(0.8, 0.7, math.radians(35))
    cube = (1.2, 1.05)
    sim = Simulation(Scenario(cubes=(Pose(*cube, 0.4),), robot_starts={1: robot}))
    sim.spawn(1)
    sighting = detect_cube(sim.camera_frame(1), tables, FILTER)
    assert sighting is not None
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    seen = (
        robot.x + c * sighting.forward - s * sighting.left,
        robot.y + s * sighting.forward + c * sighting.left,
    )
    assert math.dist(seen, cube) < 0.03


def test_nothing_detected_on_an_empty_floor(tables: DistanceTables) -> None:
    assert detect_cube(shot(scene()), tables, FILTER) is None


def test_robots_and_walls_are_never_taken_for_cubes(tables: DistanceTables) -> None:
    """Robots of every hue (one inert, so dull), inner and border walls, with camera noise."""
    starts = {
        i: Pose(0.35 + 0.3 * (i % 4), 0.4 + 0.9 * (i // 4), 0.0) for i in range(len(ROBOT_HUES_DEG))
    }
    sim = Simulation(Scenario(walls=(Wall(1.0, 0.9, 1.0, 1.3),), robot_starts=starts))
    for rid in starts:
        sim.spawn(rid)
    sim.make_inert(3)
    world = sim.scene()
    rng = np.random.default_rng(11)
    for k in range(36):
        heading = 2 * math.pi * k / 36
        for x, y in ((1.0, 0.6), (0.2, 1.6), (1.8, 1.0)):
            image = render(CAM, x, y, heading, world, sim.noise.camera_sigma, rng)
            assert detect_cube(image, tables, FILTER) is None
            assert not ImageFilter.hue_mask(
                FILTER.hue(image), tables.cube_hue, tables.hue_tolerance
            ).any()


def test_the_bottom_most_cube_is_the_one_detected(tables: DistanceTables) -> None:
    for near_side in (1.0, -1.0):
        near, far = (0.3, near_side * 0.06), (0.6, -near_side * 0.12)
        sighting = detect_cube(shot(scene([(*far, 0.0), (*near, 0.0)])), tables, FILTER)
        assert sighting is not None
        assert sighting.forward == pytest.approx(near[0], abs=0.02)
        assert sighting.left == pytest.approx(near[1], abs=0.02)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_cube_cut_off_by_the_edge_of_the_view_never_reads_as_far_away(
    tables: DistanceTables, side: float
) -> None:
    """Sliding a cube out of the view sideways: it is seen where it is, or not at all.

    Perspective hides a cut-off cube's bottom rows, so its first row lies higher and
    would read as a cube up to a metre away (seen in a run, beyond the wall)."""
    seen = 0
    for forward in (0.2, 0.3, 0.45, 0.6):
        edge = forward * math.tan(math.radians(CAM.hfov_deg / 2))
        for k in range(21):
            left = side * (edge - CUBE + k * CUBE / 10)
            sighting = detect_cube(shot(scene([(forward, left, 0.0)])), tables, FILTER)
            if sighting is not None:
                seen += 1
                assert sighting.forward == pytest.approx(forward, abs=0.03), (forward, left)
                assert sighting.left == pytest.approx(left, abs=0.03), (forward, left)
    assert seen > 0, "a cube wholly in view next to the edge is still seen"


def test_of_two_cubes_on_one_row_the_left_one_is_found_first(tables: DistanceTables) -> None:
    sighting = detect_cube(shot(scene([(0.4, -0.08, 0.0), (0.4, 0.08, 0.0)])), tables, FILTER)
    assert sighting is not None and sighting.left == pytest.approx(0.08, abs=0.02)


def test_detect_rejects_an_image_of_another_size(tables: DistanceTables) -> None:
    with pytest.raises(ValueError):
        detect_cube(np.zeros((30, 40, 3), dtype=np.uint8), tables, FILTER)


# density (6.2.2) -------------------------------------------------------------------------------
def three_shots(s: Scene) -> list[np.ndarray]:
    return [shot(s, heading) for heading in HEADINGS]


def test_density_is_zero_without_cubes(tables: DistanceTables) -> None:
    estimate = density(three_shots(scene()), tables, FILTER, HEADINGS)
    assert estimate.density == 0.0 and estimate.shares == (0.0, 0.0, 0.0)
    assert estimate.densest is None and estimate.centre is None


def test_density_grows_with_the_cubes_in_view(tables: DistanceTables) -> None:
    row = [(0.45, 0.075 * i - 0.15, 0.0) for i in range(5)]
    values = [
        density(three_shots(scene(row[:n])), tables, FILTER, HEADINGS).density for n in range(6)
    ]
    assert values[0] == 0.0
    assert all(a < b for a, b in pairwise(values))
    assert values[-1] < 3.0


def test_density_is_the_sum_of_the_shares(tables: DistanceTables) -> None:
    estimate = density(
        three_shots(scene([(0.4, 0.0, 0.0), (0.5, 0.2, 0.3)])), tables, FILTER, HEADINGS
    )
    assert estimate.density == pytest.approx(sum(estimate.shares))
    assert 0.0 < estimate.density <= 3.0


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_centre_of_density_lies_where_the_cubes_are(tables: DistanceTables, side: float) -> None:
    cluster = [(0.45, 0.2, 0.0), (0.5, 0.26, 0.5), (0.52, 0.18, 1.0), (0.42, 0.27, 0.2)]
    cubes = [(x, side * y, t) for x, y, t in cluster]
    estimate = density(three_shots(scene(cubes)), tables, FILTER, HEADINGS)
    assert estimate.densest == (2 if side > 0 else 0), "the image turned towards the cubes"
    assert estimate.centre is not None
    mean = np.mean([(x, y) for x, y, _ in cubes], axis=0)
    assert estimate.centre[1] * side > 0.1
    assert math.dist(estimate.centre, mean) < 0.08


@pytest.mark.parametrize("width", [1, 19, 63])
def test_a_cube_filling_the_bottom_of_the_image_has_a_centre(
    tables: DistanceTables, width: int
) -> None:
    """A cube at the robot's front fills the image's bottom rows; the weighted mean of its
    pixels' rows, all 59, once came out as 59.00000000000001 and raised (rounding)."""
    image = np.full((CAM.height, CAM.width, 3), FLOOR_RGB, dtype=np.uint8)
    image[40:, :width] = CUBE_RGB
    estimate = density([image], tables, FILTER, [0.0])
    assert estimate.centre is not None
    assert estimate.centre[0] == pytest.approx(tables.row2meter[-1])
    assert estimate.centre[1] > 0, "the cube is on the left of the image"


def test_density_needs_one_heading_per_image(tables: DistanceTables) -> None:
    with pytest.raises(ValueError):
        density(three_shots(scene()), tables, FILTER, (0.0, 20.0))


# tables and calibration ------------------------------------------------------------------------
def test_locate_signs_and_range(tables: DistanceTables) -> None:
    forward, left = tables.locate(30, 10)
    assert forward > 0 and left > 0
    assert tables.locate(30, 70)[1] < 0
    assert tables.locate(30, 39.5)[1] == 0.0
    assert tables.locate(30.5, 39.5)[0] == pytest.approx(
        (tables.row2meter[30] + tables.row2meter[31]) / 2
    )
    with pytest.raises(ValueError):
        tables.locate(60, 40)


def test_tables_round_trip_through_json(tables: DistanceTables, tmp_path: Path) -> None:
    path = tmp_path / "tables.json"
    tables.save(path)
    assert DistanceTables.load(path).to_json() == tables.to_json()
    raw = json.loads(path.read_text())
    assert raw["row2meter"][0] is None, "NaN is written as JSON null"
    with pytest.raises(ValueError):
        DistanceTables.from_json({**raw, "format": "something else"})
    with pytest.raises(ValueError):
        DistanceTables.from_json({**raw, "y_factor": raw["y_factor"][:-1]})


def test_calibrated_tables_are_plausible(calibrated: DistanceTables) -> None:
    assert calibrated.cube_hue == FILTER.hue_of_rgb(*CUBE_RGB)
    assert len(calibrated.row2meter) == CAM.height and calibrated.image_width == CAM.width
    rows = [i for i, d in enumerate(calibrated.row2meter) if math.isfinite(d)]
    assert rows == list(range(rows[0], CAM.height)), "one contiguous range, down to the bottom"
    assert rows[0] <= 5, "calibrated out to about 1.5 m"
    distances = [calibrated.row2meter[i] for i in rows]
    assert all(a > b for a, b in pairwise(distances)), "lower rows are nearer"
    for i in range(CAM.height):
        if i in rows:
            assert calibrated.min_cube_px[i] >= 1
            assert calibrated.y_factor[i] > 0 and calibrated.y_factor_minus[i] > 0
            assert calibrated.y_factor[i] == pytest.approx(calibrated.y_factor_minus[i], rel=0.05)
        else:
            assert calibrated.min_cube_px[i] == 0 and math.isnan(calibrated.y_factor[i])


def test_calibration_is_reproducible(calibrated: DistanceTables) -> None:
    assert calibrate().to_json() == calibrated.to_json()


def test_packaged_tables_are_a_fresh_calibration(calibrated: DistanceTables) -> None:
    assert default_tables().to_json() == calibrated.to_json()


def test_console_script_writes_the_tables(
    calibrated: DistanceTables, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(calibration, "calibrate", lambda: calibrated)
    out = tmp_path / "out.json"
    calibration.main(["--out", str(out)])
    assert DistanceTables.load(out).to_json() == calibrated.to_json()
