"""Straightforward per-row and per-column forms of the image recognition, as references.

`clustering.vision`, `clustering.bodies`, `clustering.walls` and `robotics.imagefilter` do
the same work in whole-array operations; `test_vision_equivalence.py` requires their results
to be identical to these, and `benchmarks/vision_bench.py` times both.  These follow the
thesis' description step by step and are easy to check by reading; keep them unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from clustering.bodies import BODY_RADIUS_M, MIN_COLUMNS
from clustering.vision import CubeSighting, DensityEstimate, DistanceTables
from clustering.walls import CUBE_HALF_M, WALL_MIN_VALUE
from robotics.imagefilter import HUE_LEVELS, NO_HUE, ImageFilter

SQRT2 = math.sqrt(2.0)


def hue(image_filter: ImageFilter, rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """`ImageFilter.hue`: the formula of thesis 6.1.2 on every pixel."""
    px = rgb.astype(np.int32)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    top, chroma = px.max(axis=2), np.ptp(px, axis=2)
    span = np.maximum(chroma, 1).astype(np.float32)
    sixths = np.where(
        top == r, (g - b) / span, np.where(top == g, (b - r) / span + 2.0, (r - g) / span + 4.0)
    )
    levels = np.rint(sixths * (HUE_LEVELS / 6.0)).astype(np.int32) % HUE_LEVELS
    no_hue = (
        (chroma == 0)
        | (chroma < image_filter.min_saturation * top)
        | (top < image_filter.min_value * 255.0)
    )
    return np.where(no_hue, NO_HUE, levels).astype(np.uint8)


def hue_mask(hues: npt.NDArray[np.uint8], target: int, tolerance: int) -> npt.NDArray[np.bool_]:
    """`ImageFilter.hue_mask`: circular hue distance on every pixel."""
    gap = np.abs(hues.astype(np.int16) - target) % HUE_LEVELS
    near = np.minimum(gap, HUE_LEVELS - gap) <= tolerance
    return np.asarray(near & (hues != NO_HUE))


def runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, end) inclusive of each run of True in a 1-D mask, left to right."""
    edges = np.flatnonzero(np.diff(np.concatenate(([False], mask, [False])).astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def cube_mask(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> npt.NDArray[np.bool_]:
    return hue_mask(hue(image_filter, rgb), tables.cube_hue, tables.hue_tolerance)


def detect_cube(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> CubeSighting | None:
    """`vision.detect_cube`: rows bottom up, each left to right, one row at a time."""
    last = tables.image_width - 1
    cut = np.zeros(tables.image_width, dtype=bool)
    cube_hue = cube_mask(rgb, tables, image_filter)
    for row in range(tables.height - 1, -1, -1):
        need = tables.min_cube_px[row]
        for start, end in runs(cube_hue[row]):
            if (start == 0) != (end == last) or cut[start : end + 1].any():
                cut[start : end + 1] = True
                continue
            if need and end - start + 1 >= need:
                centre = (start + end) / 2.0
                forward, left = tables.locate(row, centre)
                return CubeSighting(row, start, end, centre, forward, left)
    return None


def robots_seen(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> npt.NDArray[np.float64]:
    """`bodies.robots_seen`: each run of body columns located on its own."""
    hues = hue(image_filter, rgb)
    painted = (hues != NO_HUE) & ~hue_mask(hues, tables.cube_hue, tables.hue_tolerance)
    solid = painted.copy()
    solid[0] = False
    solid[1:] &= painted[:-1]
    lowest = tables.height - 1 - np.argmax(solid[::-1], axis=0)
    centres = []
    for start, end in runs(solid.any(axis=0)):
        if end - start + 1 < MIN_COLUMNS:
            continue
        cols = np.arange(start, end + 1)
        row = int(lowest[cols].max())
        forward, left = tables.locate(row, float(cols[lowest[cols] == row].mean()))
        if math.isfinite(forward) and math.isfinite(left):
            k = (forward - CUBE_HALF_M + BODY_RADIUS_M) / forward
            centres.append((forward * k, left * k))
    return np.asarray(centres, dtype=np.float64).reshape(-1, 2)


def wall_feet(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> npt.NDArray[np.float64]:
    """`walls.wall_feet`: one column at a time."""
    hueless = hue(image_filter, rgb) == NO_HUE
    bright = rgb.max(axis=2) >= WALL_MIN_VALUE * 255.0
    wall, floor = hueless & bright, hueless & ~bright
    height = tables.height
    lowest = height - 1 - np.argmax(wall[::-1], axis=0)
    feet = []
    for col in np.flatnonzero(wall.any(axis=0)):
        row = int(lowest[col])
        if row == height - 1 or not floor[row + 1, col]:
            continue
        forward, left = tables.locate(row, float(col))
        if math.isfinite(forward) and math.isfinite(left):
            scale = (forward - CUBE_HALF_M) / forward
            feet.append((forward - CUBE_HALF_M, left * scale))
    return np.asarray(feet, dtype=np.float64).reshape(-1, 2)


def footprint_rows(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.intp]:
    """`vision._footprint_rows`: one row at a time, from the bottom up."""
    height = mask.shape[0]
    below = np.full(mask.shape, height - 1, dtype=np.intp)
    for row in range(height - 2, -1, -1):
        below[row] = np.where(mask[row + 1], below[row + 1], row)
    return below


def density(
    images: Sequence[npt.NDArray[np.uint8]],
    tables: DistanceTables,
    image_filter: ImageFilter,
    headings_deg: Sequence[float],
) -> DensityEstimate:
    """`vision.density`, on the reference hues and footprint rows."""
    masks = [cube_mask(image, tables, image_filter) for image in images]
    shares = tuple(float(mask.mean()) for mask in masks)
    total = math.fsum(shares)
    if total == 0.0:
        return DensityEstimate(0.0, shares, None, None)
    densest = int(np.argmax(shares))
    rows, cols = np.nonzero(masks[densest])
    floor_rows = footprint_rows(masks[densest])[rows, cols]
    weights = np.asarray(tables.y_factor)[floor_rows] ** 2
    known = np.isfinite(weights)
    if not known.any():
        return DensityEstimate(total, shares, densest, None)
    weights, floor_rows, cols = weights[known], floor_rows[known], cols[known]
    row = min(float(np.average(floor_rows, weights=weights)), tables.height - 1.0)
    forward, left = tables.locate(row, float(np.average(cols, weights=weights)))
    offset = (tables.image_width - 1) / 2.0 - cols
    factor = np.where(
        offset > 0,
        np.asarray(tables.y_factor)[floor_rows],
        np.asarray(tables.y_factor_minus)[floor_rows],
    )
    ahead = np.asarray(tables.row2meter, dtype=np.float64)[floor_rows]
    aside = (offset * factor).astype(np.float64)
    spread = SQRT2 * math.sqrt(
        float(np.average((ahead - forward) ** 2 + (aside - left) ** 2, weights=weights))
    )
    turn = math.radians(headings_deg[densest])
    c, s = math.cos(turn), math.sin(turn)
    centre = (c * forward - s * left, s * forward + c * left)
    return DensityEstimate(total, shares, densest, centre, spread if math.isfinite(spread) else 0.0)
