"""Other robots in the camera image (thesis chapter 3: tell cubes, robots and walls apart).

The robots are painted in hues other than the cubes' red, and the floor and walls have no
hue at all (6.1.2), so a robot body is a patch of hue that is not the cube hue.  The
lowest row of that patch is where the body's front meets the floor, and the distance
tables of 6.2.1 say where that is, as they do for a cube.  Only the patch's lowest row
will do: a camera looking down sees the rim of a body's top stick out past its foot at
either side, and those columns would read as floor far beyond the body.

The PSDs cannot tell a robot from a wall and read too far once two robots touch (thesis
2.1), so two Pushers can go for one cube without either knowing.  At a cube near a wall
that has cost runs their single cluster: one robot went round the cube or swept it closer
to the wall, and the other then pushed it into the wall (seed 2, 280 s and 1096 s).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from clustering.vision import DistanceTables, runs
from clustering.walls import CUBE_HALF_M
from robotics.imagefilter import NO_HUE, ImageFilter

MIN_COLUMNS = 3
"""Columns a body must span to count: a robot 1 m off still spans nine."""
BODY_RADIUS_M = 0.06
"""The tables give the centre of a cube whose front is on a row; a body whose front is
there has its centre half a cube nearer and a body radius farther."""


def robots_seen(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> npt.NDArray[np.float64]:
    """(N, 2) (forward, left) centres of the robot bodies in view, nearest part first seen.

    Bodies side by side in the image count as one, at the nearer one's place.  A body that
    reaches the bottom edge stands nearer than the nearest floor in view; it is put on the
    bottom row, as far as it can be.  A pixel counts as painted only with a painted pixel
    above it, so that one whose hue camera noise moved cannot make a body."""
    if rgb.shape[:2] != (tables.height, tables.image_width):
        raise ValueError(f"image {rgb.shape} does not match tables for {tables.image_width} cols")
    hues = image_filter.hue(rgb)
    painted = (hues != NO_HUE) & ~image_filter.hue_mask(hues, tables.cube_hue, tables.hue_tolerance)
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
