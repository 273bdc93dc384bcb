"""Image recognition of SIR (thesis 5.3): cube detection (6.2.1) and density estimation (6.2.2).

Both work on hues only (6.1.2).  Where a cube is comes from its lowest visible image row and
its column offset from the image centre, through the per-camera `DistanceTables` that the
thesis measured by hand and `clustering.calibration` measures in a rendered world.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robotics.imagefilter import HUE_LEVELS, ImageFilter

TABLES_FORMAT = "swarm-distance-tables/1"
SQRT2 = math.sqrt(2.0)
"""Format tag of the tables JSON, checked by `DistanceTables.from_json`."""


@dataclass(frozen=True)
class DistanceTables:
    """The thesis' row2Meter, yFactor and yFactorMinus tables plus the cube's hue (6.2.1).

    Entry i of each table is for image row i (row 0 at the top).  NaN in the float tables and 0
    in `min_cube_px` mark rows the calibration never saw a cube's lowest pixel on (beyond its
    range): no distance is known there, so the detector does not scan them.  Compare tables by
    `to_json()`, as those NaNs make `==` false even for identical tables.
    """

    row2meter: tuple[float, ...]
    """Forward distance (m) from the robot centre to the centre of a cube whose lowest visible
    pixel is on row i."""
    y_factor: tuple[float, ...]
    """Lateral metres per pixel of column offset, for objects left of the image centre."""
    y_factor_minus: tuple[float, ...]
    """The same for objects right of the image centre (the thesis keeps two tables)."""
    min_cube_px: tuple[int, ...]
    """Shortest run of cube-hue pixels on row i that counts as a cube."""
    cube_hue: int
    """Hue of the cubes on the 0..252 scale of `ImageFilter`."""
    hue_tolerance: int
    """Largest hue deviation (levels) of a pixel still taken as cube-coloured."""
    image_width: int = 80
    """Columns of the camera image; the column offset is measured from its centre."""

    def __post_init__(self) -> None:
        rows = len(self.row2meter)
        lengths = {len(self.y_factor), len(self.y_factor_minus), len(self.min_cube_px)}
        if rows == 0 or lengths != {rows}:
            raise ValueError("all distance tables need one entry per image row")
        if not 0 <= self.cube_hue < HUE_LEVELS or self.hue_tolerance < 0:
            raise ValueError(f"bad cube hue {self.cube_hue} or tolerance {self.hue_tolerance}")
        if self.image_width <= 0 or any(n < 0 for n in self.min_cube_px):
            raise ValueError("image width must be positive and minimum run lengths >= 0")

    @property
    def height(self) -> int:
        """Rows of the camera image."""
        return len(self.row2meter)

    def locate(self, row: float, col: float) -> tuple[float, float]:
        """(forward, left) metres in the robot's local frame (6.1.1: x forward, y left).

        `row` and `col` are pixel indices and may be fractional (a mean position, as in 6.2.2);
        tables are interpolated linearly between rows.  NaN outside the calibrated rows.
        """
        if not 0.0 <= row <= self.height - 1:
            raise ValueError(f"row {row} is outside 0..{self.height - 1}")
        offset = (self.image_width - 1) / 2.0 - col
        factor = self.y_factor if offset > 0.0 else self.y_factor_minus
        return _at_row(self.row2meter, row), offset * _at_row(factor, row)

    def locate_pixels(
        self, rows: npt.NDArray[np.intp], cols: npt.NDArray[np.intp]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """`locate` for many whole pixels at once, with its results: (forward, left) arrays."""
        forward, left = self._pixel_places
        return forward[rows], left[rows, cols]

    @functools.cached_property
    def _pixel_places(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """`locate` of every whole pixel: forward by row, left by row and column."""
        offset = (self.image_width - 1) / 2.0 - np.arange(self.image_width)
        factor = np.where(
            offset > 0,
            np.asarray(self.y_factor)[:, np.newaxis],
            np.asarray(self.y_factor_minus)[:, np.newaxis],
        )
        left = (offset * factor).astype(np.float64, copy=False)
        return np.asarray(self.row2meter, dtype=np.float64), left

    def to_json(self) -> dict[str, Any]:
        """Plain JSON data; NaN, which JSON lacks, is written as null."""
        return {
            "format": TABLES_FORMAT,
            "image_width": self.image_width,
            "cube_hue": self.cube_hue,
            "hue_tolerance": self.hue_tolerance,
            "row2meter": [_or_null(v) for v in self.row2meter],
            "y_factor": [_or_null(v) for v in self.y_factor],
            "y_factor_minus": [_or_null(v) for v in self.y_factor_minus],
            "min_cube_px": list(self.min_cube_px),
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> DistanceTables:
        if data.get("format") != TABLES_FORMAT:
            raise ValueError(f"not distance tables of format {TABLES_FORMAT!r}")
        try:
            return DistanceTables(
                row2meter=_floats(data["row2meter"]),
                y_factor=_floats(data["y_factor"]),
                y_factor_minus=_floats(data["y_factor_minus"]),
                min_cube_px=tuple(int(n) for n in data["min_cube_px"]),
                cube_hue=int(data["cube_hue"]),
                hue_tolerance=int(data["hue_tolerance"]),
                image_width=int(data["image_width"]),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"bad distance tables: {exc!r}") from exc

    @staticmethod
    def load(path: str | Path) -> DistanceTables:
        return DistanceTables.from_json(json.loads(Path(path).read_text(encoding="utf-8")))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n", encoding="utf-8")


def default_tables() -> DistanceTables:
    """The tables calibrated for the default EyeBot model, shipped as package data."""
    text = resources.files("clustering").joinpath("data/eyebot_tables.json").read_text("utf-8")
    return DistanceTables.from_json(json.loads(text))


@dataclass(frozen=True)
class CubeSighting:
    """The first cube run found by the 6.2.1 scan, and where it puts the cube."""

    row: int
    start: int
    """First column of the run."""
    end: int
    """Last column of the run (inclusive)."""
    centre: float
    """Mean of start and end: the column the lateral offset is taken from."""
    forward: float
    """Metres ahead of the robot centre, local frame (6.1.1)."""
    left: float
    """Metres to the left of the robot centre, local frame (6.1.1)."""


def runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, end) inclusive of each run of True in a 1-D mask, left to right."""
    edges = np.flatnonzero(np.diff(np.concatenate(([False], mask, [False])).astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


@dataclass(frozen=True)
class HueImage:
    """A camera frame as the detectors read it, converted once (6.1.2).

    A frame is looked at for cubes, robots and walls, and its conversion to hues costs
    more than those scans together; SIR and the behaviours convert each frame once, whole,
    and hand the result to every detector that looks at it, where the thesis (6.2.1)
    converted one row at a time (docs/decisions.md, "Each camera frame is converted to
    hues once, whole").
    """

    hues: npt.NDArray[np.uint8]
    """(H, W) hues of `ImageFilter.hue`."""
    value: npt.NDArray[np.uint8]
    """(H, W) brightest channel of each pixel: a wall is bright where it has no hue."""
    cube: npt.NDArray[np.bool_]
    """(H, W) pixels of the cube hue, within the tables' tolerance."""

    @staticmethod
    def of(
        rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
    ) -> HueImage:
        """Convert an RGB frame for detectors using `tables` (their cube hue and size)."""
        if rgb.shape[:2] != (tables.height, tables.image_width):
            raise ValueError(
                f"image {rgb.shape} does not match tables for {tables.image_width} cols"
            )
        hues, value = image_filter.hue_and_value(rgb)
        return HueImage(
            hues, value, image_filter.hue_mask(hues, tables.cube_hue, tables.hue_tolerance)
        )


def detect_cube(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> CubeSighting | None:
    """`detect_cube_in` on an RGB frame."""
    return detect_cube_in(HueImage.of(rgb, tables, image_filter), tables)


def detect_cube_in(image: HueImage, tables: DistanceTables) -> CubeSighting | None:
    """Thesis 6.2.1: the nearest cube in a frame, or None.

    Rows are scanned from the bottom up (the nearest floor first), each left to right.  The
    EyeBot converted only the row under consideration to hues; numpy converts the whole frame
    in one pass for a fraction of the cost of sixty row conversions, and the scan, and so the
    result, is the same.  The first run of cube-hue pixels at least
    `min_cube_px[row]` long is the cube: its row gives the distance, its centre column the
    lateral offset.  Rows without a calibrated distance are skipped.

    A cube cut off by one side of the view is skipped, with every run above it in the
    same columns: perspective hides its bottom rows beyond the edge, so the rows where it
    shows lie higher than its footprint and would read as a cube far away, often beyond a
    wall.  The robot sees it properly once it turns to it.
    """
    last = tables.image_width - 1
    cut = 0
    """Columns of a cube cut off by a side of the view, in this row or one below, as bits."""
    for row, start, end in _runs_bottom_up(image.cube):
        columns = (2 << end) - (1 << start)  # bits start..end
        if (start == 0) != (end == last) or cut & columns:
            cut |= columns
            continue
        need = tables.min_cube_px[row]
        if need and end - start + 1 >= need:
            centre = (start + end) / 2.0
            forward, left = tables.locate(row, centre)
            return CubeSighting(row, start, end, centre, forward, left)
    return None


def _runs_bottom_up(mask: npt.NDArray[np.bool_]) -> Iterator[tuple[int, int, int]]:
    """(row, start, end), end inclusive, of every run of True in a 2-D mask, in the order of
    the 6.2.1 scan: rows from the bottom up, each left to right.

    All rows at once: laid end to end bottom row first, each after a False so that no run
    spans two, the rows make one line whose changes from False to True and back are the
    runs' starts and ends, in scan order.  Runs are told one by one, as the scan mostly
    stops at one of the first."""
    height, width = mask.shape
    line = np.zeros(height * (width + 1) + 1, dtype=np.bool_)
    line[:-1].reshape(height, width + 1)[:, 1:] = mask[::-1]
    changes = np.flatnonzero(line[1:] != line[:-1]).tolist()
    for first, last in zip(changes[::2], changes[1::2], strict=True):
        row, start = divmod(first, width + 1)
        yield height - 1 - row, start, last % (width + 1) - 1


@dataclass(frozen=True)
class DensityEstimate:
    """Thesis 6.2.2: how much cube colour the robot sees, and where its centre is."""

    density: float
    """Sum over the images of each one's share of cube-hue pixels: 0.0 .. number of images."""
    shares: tuple[float, ...]
    """Share of cube-hue pixels in each image, in the order given."""
    densest: int | None
    """Index of the image with the largest share (the first on ties); None if no cube is seen."""
    centre: tuple[float, float] | None
    """Centre of density as (forward, left) metres in the robot frame at heading 0; None if no
    cube is seen, or the densest image's cubes all lie beyond the calibrated rows."""
    spread: float = 0.0
    """Radius (m) round the centre that holds the densest image's cube footprint: the radius
    of the uniform disc with the weighted RMS distance of its floor points from the centre
    (sqrt 2 times that RMS).  The robot takes it for the size of the cluster it looks at
    (0.0 when `centre` is None); larger, it would take cubes a gap apart for part of it."""


def density(
    images: Sequence[npt.NDArray[np.uint8]],
    tables: DistanceTables,
    image_filter: ImageFilter,
    headings_deg: Sequence[float],
) -> DensityEstimate:
    """`density_in` on RGB frames."""
    converted = [HueImage.of(image, tables, image_filter) for image in images]
    return density_in(converted, tables, headings_deg)


def density_in(
    images: Sequence[HueImage], tables: DistanceTables, headings_deg: Sequence[float]
) -> DensityEstimate:
    """Thesis 6.2.2: cube density from images taken after turning in place by `headings_deg`.

    The thesis takes three, at 0, -20 and +20 degrees (counter-clockwise positive).  The centre
    of density is a weighted mean (row, col) of the cube-hue pixels in the densest image, found
    in the robot frame through the tables as in 6.2.1 and turned back by that image's heading.
    Two choices keep it on the cubes rather than in front of or behind them: each pixel stands
    for the floor point under it, the bottom of its column's run of cube pixels, because the
    tables give distances for a cube's lowest row and a face's upper pixels would read as far
    away; and each weighs the floor area one pixel covers there (y_factor squared), so that a
    far cube, small in the image, counts as much as a near one (the thesis does not say its
    weights; docs/decisions.md, "The centre of density is weighted by floor area, and the
    cluster point moves half-way").
    """
    if len(images) != len(headings_deg) or not images:
        raise ValueError("give one heading per image, and at least one image")
    masks = [image.cube for image in images]
    shares = tuple(float(mask.mean()) for mask in masks)
    total = math.fsum(shares)
    if total == 0.0:
        return DensityEstimate(0.0, shares, None, None)
    densest = int(np.argmax(shares))
    rows, cols = np.nonzero(masks[densest])
    floor_rows = _footprint_rows(masks[densest])[rows, cols]
    weights = np.asarray(tables.y_factor)[floor_rows] ** 2
    known = np.isfinite(weights)
    if not known.any():
        return DensityEstimate(total, shares, densest, None)
    weights, floor_rows, cols = weights[known], floor_rows[known], cols[known]
    # The mean of rows all at the bottom came out as 59.00000000000001 (rounding), outside
    # the tables: a robot facing a cube at its front crashed its clustering on it.
    row = min(float(np.average(floor_rows, weights=weights)), tables.height - 1.0)
    forward, left = tables.locate(row, float(np.average(cols, weights=weights)))
    ahead, aside = tables.locate_pixels(floor_rows, cols)
    spread = SQRT2 * math.sqrt(
        float(np.average((ahead - forward) ** 2 + (aside - left) ** 2, weights=weights))
    )
    turn = math.radians(headings_deg[densest])
    c, s = math.cos(turn), math.sin(turn)
    centre = (c * forward - s * left, s * forward + c * left)
    return DensityEstimate(total, shares, densest, centre, spread if math.isfinite(spread) else 0.0)


def _footprint_rows(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.intp]:
    """For each pixel, the lowest row of the vertical run of True it belongs to in its column.

    That is the row above the first False below the pixel (the bottom row if there is
    none), found for all pixels at once by a running minimum from the bottom up."""
    height = mask.shape[0]
    false_rows = np.where(mask, height, np.arange(height)[:, np.newaxis])
    first_false = np.minimum.accumulate(false_rows[::-1], axis=0)[::-1]
    below = np.full(mask.shape, height - 1, dtype=np.intp)
    below[:-1] = first_false[1:] - 1
    return below


def _at_row(table: Sequence[float], row: float) -> float:
    """Linear interpolation of a per-row table at a fractional row; NaN propagates."""
    low = math.floor(row)
    frac = row - low
    if frac == 0.0:
        return table[low]
    return (1.0 - frac) * table[low] + frac * table[low + 1]


def _or_null(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _floats(values: Sequence[float | None]) -> tuple[float, ...]:
    return tuple(math.nan if v is None else float(v) for v in values)
