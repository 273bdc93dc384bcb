"""The whole-array image recognition gives exactly the results of the reference forms.

`vision_reference` holds the per-row and per-column forms the recognition is defined by.
The hue conversion is compared on every 24-bit colour; the detectors on camera frames
rendered in generated arenas (with and without camera noise), on random-noise images, and on
images built to hit the edge cases of each scan.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from clustering.bodies import robots_seen, robots_seen_in
from clustering.vision import (
    HueImage,
    _footprint_rows,
    default_tables,
    density,
    density_in,
    detect_cube,
    detect_cube_in,
)
from clustering.walls import wall_feet, wall_feet_in
from robotics.imagefilter import HUE_LEVELS, NO_HUE, ImageFilter
from tests.clustering import vision_reference as ref
from tests.clustering.arena_frames import arena_frames
from world.model import CUBE_RGB, FLOOR_RGB, ROBOT_HUES_DEG, WALL_RGB, hue_rgb

FILTER = ImageFilter()
FILTERS = (FILTER, ImageFilter(0.0, 0.0), ImageFilter(0.5, 0.3), ImageFilter(0.95, 0.9))
TABLES = default_tables()
HEIGHT, WIDTH = TABLES.height, TABLES.image_width
HEADINGS = (-20.0, 0.0, 20.0)


# hue conversion ---------------------------------------------------------------------------
def test_hue_is_the_reference_on_every_colour() -> None:
    """All 2**24 colours, sixteen red levels to an image."""
    g, b = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    for low in range(0, 256, 16):
        r = np.arange(low, low + 16)[:, np.newaxis, np.newaxis]
        image = np.stack(np.broadcast_arrays(r, g, b), axis=-1).astype(np.uint8).reshape(-1, 256, 3)
        np.testing.assert_array_equal(FILTER.hue(image), ref.hue(FILTER, image))


@pytest.mark.parametrize("image_filter", FILTERS)
def test_hue_is_the_reference_for_other_thresholds(image_filter: ImageFilter) -> None:
    rng = np.random.default_rng(1)
    images = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(20)]
    greys = np.repeat(np.arange(256, dtype=np.uint8), 3).reshape(16, 16, 3)
    saturated = np.zeros((6, 256, 3), dtype=np.uint8)
    for k in range(6):  # round the colour circle at full saturation and value
        saturated[k, :, k % 3] = 255
        saturated[k, :, (k + 1) % 3] = np.arange(256) if k % 2 == 0 else 255 - np.arange(256)
    for image in (*images, greys, saturated, saturated // 3, saturated[:, ::-1]):
        hues, value = image_filter.hue_and_value(image)
        np.testing.assert_array_equal(hues, ref.hue(image_filter, image))
        np.testing.assert_array_equal(value, image.max(axis=2))


def test_hue_takes_odd_shapes_and_views() -> None:
    image = np.random.default_rng(2).integers(0, 256, (9, 7, 3), dtype=np.uint8)
    for view in (image[:1], image[:, :1], image[::2, ::-3], image.transpose(1, 0, 2), image[:0]):
        np.testing.assert_array_equal(FILTER.hue(view), ref.hue(FILTER, view))


def test_hue_mask_is_the_reference_for_every_hue() -> None:
    hues = np.arange(256, dtype=np.uint8).reshape(16, 16)
    for target in (0, 1, 5, 126, 250, HUE_LEVELS - 1):
        for tolerance in (0, 1, 3, 40, 126, 127, 300):
            np.testing.assert_array_equal(
                ImageFilter.hue_mask(hues, target, tolerance), ref.hue_mask(hues, target, tolerance)
            )
    assert not ImageFilter.hue_mask(np.full(4, NO_HUE, dtype=np.uint8), 0, 300).any()


# detectors ----------------------------------------------------------------------------------
def same_array(ours: npt.NDArray[np.generic], theirs: npt.NDArray[np.generic]) -> bool:
    """Equal to the bit: shape, dtype and bytes (so -0.0 is not 0.0)."""
    return (
        ours.shape == theirs.shape
        and ours.dtype == theirs.dtype
        and ours.tobytes() == theirs.tobytes()
    )


def assert_same(rgb: npt.NDArray[np.uint8]) -> HueImage:
    """Every detector on one frame, converted once as SIR does and through the RGB forms."""
    image = HueImage.of(rgb, TABLES, FILTER)
    assert same_array(image.hues, ref.hue(FILTER, rgb))
    assert same_array(image.value, rgb.max(axis=2))
    assert same_array(image.cube, ref.cube_mask(rgb, TABLES, FILTER))
    assert same_array(_footprint_rows(image.cube), ref.footprint_rows(image.cube))
    sighting = repr(ref.detect_cube(rgb, TABLES, FILTER))
    assert repr(detect_cube_in(image, TABLES)) == sighting
    assert repr(detect_cube(rgb, TABLES, FILTER)) == sighting
    robots = ref.robots_seen(rgb, TABLES, FILTER)
    assert same_array(robots_seen_in(image, TABLES), robots)
    assert same_array(robots_seen(rgb, TABLES, FILTER), robots)
    feet = ref.wall_feet(rgb, TABLES, FILTER)
    assert same_array(wall_feet_in(image, TABLES), feet)
    assert same_array(wall_feet(rgb, TABLES, FILTER), feet)
    return image


def assert_same_density(frames: list[npt.NDArray[np.uint8]]) -> None:
    headings = HEADINGS[: len(frames)]
    estimate = repr(ref.density(frames, TABLES, FILTER, headings))
    images = [HueImage.of(frame, TABLES, FILTER) for frame in frames]
    assert repr(density_in(images, TABLES, headings)) == estimate
    assert repr(density(frames, TABLES, FILTER, headings)) == estimate


@pytest.mark.parametrize(("seed", "noise"), [(1, True), (2, True), (3, False), (4, False)])
def test_detectors_are_the_reference_on_arena_frames(seed: int, noise: bool) -> None:
    frames = list(arena_frames(seed, noise, 60))
    sightings = robots = feet = 0
    for frame in frames:
        image = assert_same(frame)
        sightings += detect_cube_in(image, TABLES) is not None
        robots += len(robots_seen_in(image, TABLES)) > 0
        feet += len(wall_feet_in(image, TABLES)) > 0
    for k in range(0, len(frames) - 2, 3):
        assert_same_density(frames[k : k + 3])
    assert min(sightings, robots, feet) >= 5, "the frames show cubes, robots and walls"
    assert sightings < len(frames), "and some show no cube"


def blocks(rng: np.random.Generator) -> npt.NDArray[np.uint8]:
    """Floor with rectangles of the arena's colours, often at the image's edges."""
    palette = [CUBE_RGB, CUBE_RGB, WALL_RGB, FLOOR_RGB] + [hue_rgb(h) for h in ROBOT_HUES_DEG]
    image = np.full((HEIGHT, WIDTH, 3), FLOOR_RGB, dtype=np.uint8)
    for _ in range(int(rng.integers(1, 12))):
        top, left = int(rng.integers(0, HEIGHT)), int(rng.integers(-10, WIDTH))
        bottom, right = top + int(rng.integers(1, 30)), left + int(rng.integers(1, 40))
        image[top:bottom, max(left, 0) : right] = palette[int(rng.integers(len(palette)))]
    return image


def test_detectors_are_the_reference_on_random_images() -> None:
    rng = np.random.default_rng(9)
    frames = [rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8) for _ in range(10)]
    frames += [blocks(rng) for _ in range(80)]
    frames += [np.clip(f + rng.normal(0, 6, f.shape), 0, 255).astype(np.uint8) for f in frames]
    sightings = 0
    for frame in frames:
        sightings += detect_cube_in(assert_same(frame), TABLES) is not None
    for k in range(0, len(frames) - 2, 3):
        assert_same_density(frames[k : k + 3])
    assert 30 < sightings < len(frames) - 30


def image_with(*patches: tuple[int, int, int, int, tuple[int, int, int]]) -> npt.NDArray[np.uint8]:
    """Floor with (top, bottom, left, right, rgb) patches, bottom and right exclusive."""
    image = np.full((HEIGHT, WIDTH, 3), FLOOR_RGB, dtype=np.uint8)
    for top, bottom, left, right, rgb in patches:
        image[top:bottom, left:right] = rgb
    return image


ROBOT_RGB = hue_rgb(ROBOT_HUES_DEG[0])
EDGE_CASES = {
    "empty floor": image_with(),
    "black": np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8),
    "all cube": image_with((0, HEIGHT, 0, WIDTH, CUBE_RGB)),
    "cube across the bottom row": image_with((HEIGHT - 1, HEIGHT, 0, WIDTH, CUBE_RGB)),
    "cube on the bottom row": image_with((HEIGHT - 1, HEIGHT, 30, 50, CUBE_RGB)),
    "cube at the left edge": image_with((40, 50, 0, 12, CUBE_RGB)),
    "cube at the right edge": image_with((40, 50, WIDTH - 12, WIDTH, CUBE_RGB)),
    "cut cube below a whole one": image_with(
        (40, 50, 0, 12, CUBE_RGB), (20, 39, 5, 20, CUBE_RGB), (30, 36, 40, 60, CUBE_RGB)
    ),
    "cut cube widening upwards": image_with(
        (45, 50, WIDTH - 5, WIDTH, CUBE_RGB), (30, 45, WIDTH - 30, WIDTH - 1, CUBE_RGB)
    ),
    "cubes side by side on a row": image_with(
        (30, 40, 10, 20, CUBE_RGB), (35, 40, 50, 70, CUBE_RGB)
    ),
    "cube too small for its row": image_with((50, 51, 30, 31, CUBE_RGB)),
    "cube in uncalibrated rows only": image_with((0, 4, 20, 40, CUBE_RGB)),
    "cut cube in uncalibrated rows": image_with((2, 3, 0, 10, CUBE_RGB), (0, 2, 4, 12, CUBE_RGB)),
    "robot at the bottom edge": image_with((30, HEIGHT, 20, 50, ROBOT_RGB)),
    "robot two columns wide": image_with((30, 40, 20, 22, ROBOT_RGB)),
    "robots side by side": image_with(
        (20, 40, 10, 30, ROBOT_RGB), (25, 35, 30, 45, hue_rgb(ROBOT_HUES_DEG[3]))
    ),
    "robot at the left edge": image_with((20, 30, 0, 10, ROBOT_RGB)),
    "robots joined by the top row": image_with(
        (0, 1, 0, WIDTH, ROBOT_RGB), (20, 40, 10, 30, ROBOT_RGB), (20, 40, 50, 70, ROBOT_RGB)
    ),
    "wall on the floor": image_with((0, 20, 0, WIDTH, WALL_RGB)),
    "wall to the bottom edge": image_with((0, HEIGHT, 0, 30, WALL_RGB)),
    "wall behind a cube and a robot": image_with(
        (0, 20, 0, WIDTH, WALL_RGB), (20, 30, 10, 20, CUBE_RGB), (20, 40, 50, 60, ROBOT_RGB)
    ),
}


@pytest.mark.parametrize("name", EDGE_CASES)
def test_detectors_are_the_reference_on_edge_cases(name: str) -> None:
    frame = EDGE_CASES[name]
    assert_same(frame)
    assert_same_density([frame])
    assert_same_density([frame, EDGE_CASES["cube on the bottom row"], EDGE_CASES["empty floor"]])


def test_footprint_rows_are_the_reference_on_random_masks() -> None:
    rng = np.random.default_rng(4)
    for share in (0.0, 0.1, 0.5, 0.9, 1.0):
        for shape in ((HEIGHT, WIDTH), (1, 5), (7, 1)):
            mask = rng.random(shape) < share
            assert same_array(_footprint_rows(mask), ref.footprint_rows(mask))
