"""Other robots in the camera image (thesis chapter 3: tell cubes, robots and walls apart).

The robots are painted in hues other than the cubes' red, and the floor and walls have no
hue at all (6.1.2), so a robot body is a patch of hue that is not the cube hue.  The
lowest row of that patch is where the body's front meets the floor, and the distance
tables of 6.2.1 say where that is, as they do for a cube.  Only the patch's lowest row
will do: a camera looking down sees the rim of a body's top stick out past its foot at
either side, and those columns would read as floor far beyond the body.

The PSDs cannot tell a robot from a wall and read too far once two robots touch (thesis
2.1), so two Pushers can go for one cube without either knowing.  At a cube near a wall
one goes round the cube or sweeps it closer to the wall, and the other then pushes it
into the wall (docs/decisions.md, "A cube near a wall is left to the robot already at
it").
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import numpy.typing as npt

from clustering.vision import DistanceTables, HueImage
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
    """`robots_seen_in` on an RGB frame."""
    return robots_seen_in(HueImage.of(rgb, tables, image_filter), tables)


def robots_seen_in(image: HueImage, tables: DistanceTables) -> npt.NDArray[np.float64]:
    """(N, 2) (forward, left) centres of the robot bodies in view, nearest part first seen.

    Bodies side by side in the image count as one, at the nearer one's place.  A body that
    reaches the bottom edge stands nearer than the nearest floor in view; it is put on the
    bottom row, as far as it can be.  A pixel counts as painted only with a painted pixel
    above it, so that one whose hue camera noise moved cannot make a body."""
    painted = (image.hues != NO_HUE) & ~image.cube
    rows = np.arange(1, tables.height, dtype=np.uint16)[:, np.newaxis]
    lowest = ((painted[1:] & painted[:-1]) * rows).max(axis=0).tolist()
    """Per column, the lowest painted row below a painted one; 0 where there is none."""
    centres = []
    col = 0
    for body, group in itertools.groupby(lowest, key=bool):
        low = list(group)
        if body and len(low) >= MIN_COLUMNS:
            row = max(low)
            nearest = [c for c, r in enumerate(low, col) if r == row]
            forward, left = tables.locate(row, sum(nearest) / len(nearest))
            if math.isfinite(forward) and math.isfinite(left):
                k = (forward - CUBE_HALF_M + BODY_RADIUS_M) / forward
                centres.append((forward * k, left * k))
        col += len(low)
    return np.asarray(centres, dtype=np.float64).reshape(-1, 2)
