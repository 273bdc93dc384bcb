"""Automatic calibration of the distance tables (thesis 6.2.1), replacing the hand measurement.

The thesis measured, per robot and per image row, the distance at which a cube appears on that
row, and called it time consuming.  Here the measurement is done in a calibration world: one
cube on an empty floor, put at many known places in front of a robot at the origin, rendered by
the world's camera without noise and found with the same hue mask the detector uses.  Only
what the images show is used, never the camera geometry, so the tables stay a measurement.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from clustering.vision import DistanceTables, runs
from robotics.imagefilter import HUE_LEVELS, NO_HUE, ImageFilter
from world.camera import Scene, render
from world.model import CUBE_RGB, RobotModel

FAR_M = 1.5
"""Farthest cube centre placed: one row already spans about 25 cm there."""
STEP_RATIO = 1.01
"""Each placement is 1 % farther than the last: fine steps near, where rows are millimetres."""
LATERAL_FRACTIONS = (-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75)
"""Lateral offsets, as fractions of the half-width of the view at the cube's distance."""
RUN_FRACTION = 0.6
"""min_cube_px is this share of the narrowest run seen on a row: a safe margin below it."""
HUE_TOLERANCE = 8
"""About 11 degrees: several times the cube's hue scatter under camera noise (sigma 4 gives
about 2 levels on its darkest face), and far from every robot hue (at least 42 levels away)."""
DECIMALS = 6
"""Tables are rounded to micrometres: finer digits are float noise and would make the packaged
file differ between machines."""

EYEBOT = RobotModel()
"""The default robot, whose tables are packaged (frozen, so safe as a shared default)."""
DEFAULT_FILTER = ImageFilter()
"""The hue conversion the robots use; calibrating with another one gives tables for it."""


@dataclass(frozen=True)
class _Sighting:
    forward: float
    """Placed cube centre, metres ahead of the robot centre."""
    left: float
    row: int
    """Lowest image row showing the cube."""
    offset: float
    """Column offset of that row's run centre from the image centre, positive to the left."""
    width: int


def calibrate(
    model: RobotModel = EYEBOT,
    cube_size: float = 0.05,
    image_filter: ImageFilter = DEFAULT_FILTER,
    hue_tolerance: int = HUE_TOLERANCE,
) -> DistanceTables:
    """Measure the DistanceTables of `model`'s camera for cubes of `cube_size` metres (6.2.1).

    The cube hue is the circular mean hue of the pixels the cube changes; the calibration fails
    loudly if the hue mask then disagrees with those pixels, since every table is read off it.
    """
    camera = model.camera
    empty = _shot(model, ())
    shots = []
    for forward, left in _placements(model, cube_size):
        rgb = _shot(model, ((forward, left, cube_size),))
        shots.append((forward, left, image_filter.hue(rgb), np.any(rgb != empty, axis=2)))
    cube_hue = _circular_mean(np.concatenate([hues[cube] for _, _, hues, cube in shots]))
    sightings = []
    for forward, left, hues, cube in shots:
        mask = image_filter.hue_mask(hues, cube_hue, hue_tolerance)
        if not np.array_equal(mask, cube):
            raise RuntimeError(
                f"the hue mask ({cube_hue} +- {hue_tolerance}) does not match the cube at "
                f"({forward:.3f}, {left:.3f}): widen the tolerance or lower the ImageFilter "
                "thresholds"
            )
        sighting = _sight(mask, forward, left)
        if sighting is not None:
            sightings.append(sighting)
    rows = range(camera.height)
    by_row: dict[int, list[_Sighting]] = defaultdict(list)
    for s in sightings:
        by_row[s.row].append(s)
    # A row shows cubes over an interval of distances; its middle minimises the worst error.
    row2meter = _fill(
        rows,
        {
            r: (min(s.forward for s in ss) + max(s.forward for s in ss)) / 2
            for r, ss in by_row.items()
        },
    )
    widths = _fill(rows, {r: min(s.width for s in ss) for r, ss in by_row.items()})
    return DistanceTables(
        row2meter=row2meter,
        y_factor=_fill(rows, _lateral_factors(by_row, left_side=True)),
        y_factor_minus=_fill(rows, _lateral_factors(by_row, left_side=False)),
        min_cube_px=tuple(0 if math.isnan(w) else max(1, int(RUN_FRACTION * w)) for w in widths),
        cube_hue=cube_hue,
        hue_tolerance=hue_tolerance,
        image_width=camera.width,
    )


def _placements(model: RobotModel, cube_size: float) -> list[tuple[float, float]]:
    """Cube centres (forward, left) from touching the robot's front out to FAR_M."""
    camera = model.camera
    half_view = math.tan(math.radians(camera.hfov_deg) / 2.0)
    out = []
    forward = model.radius_m + cube_size / 2.0
    while forward <= FAR_M:
        reach = (forward - camera.forward_offset_m) * half_view
        out += [(forward, fraction * reach) for fraction in LATERAL_FRACTIONS]
        forward *= STEP_RATIO
    return out


def _shot(model: RobotModel, cubes: Sequence[tuple[float, float, float]]) -> npt.NDArray[np.uint8]:
    """The robot's camera image of the calibration world: floor and these (forward, left, size)
    cubes, the robot at the origin facing +x."""
    boxes = np.array([(x, y, 0.0, size / 2, size / 2, size) for x, y, size in cubes], dtype=float)
    scene = Scene(
        boxes.reshape(-1, 6),
        np.array([CUBE_RGB] * len(cubes), dtype=np.uint8).reshape(-1, 3),
        np.zeros((0, 4)),
        np.zeros((0, 3), dtype=np.uint8),
    )
    return render(model.camera, 0.0, 0.0, 0.0, scene)


def _circular_mean(hues: npt.NDArray[np.uint8]) -> int:
    """Mean hue level around the hue circle (the cubes are red, at the 252/0 seam)."""
    hues = hues[hues != NO_HUE]
    if hues.size == 0:
        raise RuntimeError("the calibration cube was never seen with a hue")
    angle = hues.astype(float) * (2.0 * math.pi / HUE_LEVELS)
    mean = math.atan2(float(np.sin(angle).mean()), float(np.cos(angle).mean()))
    return round(mean * HUE_LEVELS / (2.0 * math.pi)) % HUE_LEVELS


def _sight(mask: npt.NDArray[np.bool_], forward: float, left: float) -> _Sighting | None:
    """The cube's lowest row and its run there, unless the cube is cut by a side edge.

    A cut cube's run is narrower and off-centre, which would spoil min_cube_px and the lateral
    factors.  Cubes cut by the bottom edge are kept: their lowest visible row is the bottom row,
    which is exactly what row2meter is looked up with.
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0 or mask[:, 0].any() or mask[:, -1].any():
        return None
    row = int(rows[-1])
    start, end = max(runs(mask[row]), key=lambda run: run[1] - run[0])
    offset = (mask.shape[1] - 1) / 2.0 - (start + end) / 2.0
    return _Sighting(forward, left, row, offset, end - start + 1)


def _lateral_factors(by_row: dict[int, list[_Sighting]], left_side: bool) -> dict[int, float]:
    """Per row, the least-squares metres per pixel of offset (through zero) on one side."""
    factors = {}
    for row, sightings in by_row.items():
        side = [s for s in sightings if (s.offset > 0.0 if left_side else s.offset < 0.0)]
        if side:
            factors[row] = math.fsum(s.left * s.offset for s in side) / math.fsum(
                s.offset * s.offset for s in side
            )
    return factors


def _fill(rows: Sequence[int], measured: dict[int, float]) -> tuple[float, ...]:
    """A full per-row table: measured rows, linear interpolation between them, NaN beyond."""
    known = sorted(measured)
    values = np.interp(rows, known, [measured[r] for r in known])
    return tuple(
        round(float(v), DECIMALS) if known[0] <= r <= known[-1] else math.nan
        for r, v in zip(rows, values, strict=True)
    )


def main(argv: Sequence[str] | None = None) -> None:
    """`swarm-calibrate [--out PATH]`: calibrate the default EyeBot and write the tables JSON."""
    parser = argparse.ArgumentParser(prog="swarm-calibrate", description=main.__doc__)
    parser.add_argument("--out", help="file to write (default: standard output)")
    args = parser.parse_args(argv)
    tables = calibrate()
    if args.out:
        tables.save(args.out)
    else:
        print(json.dumps(tables.to_json(), indent=1))
