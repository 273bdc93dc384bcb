"""Walls in the camera image, and the stretch of wall behind a cube (thesis chapters 3, 8).

The requirements (thesis chapter 3) ask that robots recognise cubes, robots *and walls*.
The walls are white and the floor grey, both without hue (6.1.2), so a wall pixel is a
hue-less pixel brighter than the floor ever is.  Where a column's lowest wall pixel stands on bare
floor, that row is the wall's foot, and the distance tables of 6.2.1 say where it is on
the floor.  A Pusher uses this to find cubes with too little room behind them for the
go-round of 6.2.3, the cubes the thesis' robots had trouble with (chapter 8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from clustering.vision import DistanceTables, HueImage
from robotics.imagefilter import NO_HUE, ImageFilter

WALL_MIN_VALUE = 0.70
"""Least brightest-channel share (of 255) of a wall pixel: the walls' white reads 0.75 and
more at any angle under camera noise, the grey floor 0.62 at most."""
CUBE_HALF_M = 0.025
"""The tables give the centre of a cube whose front edge is on a row; the wall's foot is
that front edge, half a cube nearer."""
FIT_RADIUS_M = 0.20
"""Wall feet this near the one nearest the cube make up the stretch fitted to a line."""
MIN_FEET = 6
HALF_SPAN_M = 0.06
"""Each half is fitted on its own only if it spans this much; shorter, its direction is noise."""
CORNER_DEG = 30.0
"""The stretch's two halves, either side of the foot nearest the cube, bent by more than this
are two walls: the cube is in a corner.  Far rows span centimetres each, so the feet scatter
off a straight wall by more than near ones do; only the bend tells two walls apart."""


def wall_feet(
    rgb: npt.NDArray[np.uint8], tables: DistanceTables, image_filter: ImageFilter
) -> npt.NDArray[np.float64]:
    """`wall_feet_in` on an RGB frame."""
    return wall_feet_in(HueImage.of(rgb, tables, image_filter), tables)


def wall_feet_in(image: HueImage, tables: DistanceTables) -> npt.NDArray[np.float64]:
    """(N, 2) (forward, left) floor points of the wall's foot, one per column where it shows,
    left to right in the image.

    A column whose lowest wall pixel stands on anything but bare floor (a cube, a robot,
    the image's edge) shows the wall's top above that thing, not its foot, and is left out.
    """
    hueless = image.hues == NO_HUE
    wall = hueless & (image.value >= WALL_MIN_VALUE * 255.0)
    on_floor = wall[:-1] & (hueless[1:] ^ wall[1:])
    """Wall pixels with bare floor (hue-less, not wall) right below them."""
    # Per column, 1 + the row of the lowest wall pixel and of the lowest one on the floor,
    # 0 for none: where the two are one pixel, the column shows the wall's foot.
    rows = np.arange(1, tables.height + 1, dtype=np.uint16)[:, np.newaxis]
    lowest = (wall * rows).max(axis=0)
    footing = (on_floor * rows[:-1]).max(axis=0)
    cols = np.flatnonzero((footing == lowest) & (lowest > 0))
    forward, left = tables.locate_pixels(lowest[cols] - 1, cols)
    known = np.isfinite(forward) & np.isfinite(left)
    forward, left = forward[known], left[known]
    scale = (forward - CUBE_HALF_M) / forward
    return np.stack([forward - CUBE_HALF_M, left * scale], axis=1)


@dataclass(frozen=True)
class WallStretch:
    """A straight stretch of wall near a cube, in the frame the feet were given in."""

    gap: float
    """Distance from the cube's centre to the wall line."""
    normal: tuple[float, float]
    """Unit vector from the wall towards the cube."""
    tangent: tuple[float, float]
    """Unit vector along the wall (either way)."""
    point: tuple[float, float]
    """A point of the wall line."""

    def gap_of(self, x: float, y: float) -> float:
        """How far a point lies from the wall line, on the cube's side."""
        return (x - self.point[0]) * self.normal[0] + (y - self.point[1]) * self.normal[1]


class Corner(Exception):
    """The wall behind the cube is not straight: two walls meet there."""


def wall_behind(
    feet: npt.NDArray[np.float64], cube: tuple[float, float], within: float
) -> WallStretch | None:
    """The wall stretch within `within` of the cube's centre, or None if none is seen there.

    Raises `Corner` when the feet near the cube do not lie on one line."""
    if len(feet) == 0:
        return None
    centre = np.asarray(cube, dtype=np.float64)
    distances = np.hypot(*(feet - centre).T)
    nearest = feet[int(np.argmin(distances))]
    if float(distances.min()) > within:
        return None
    stretch = feet[np.hypot(*(feet - nearest).T) <= FIT_RADIUS_M]
    if len(stretch) < MIN_FEET:
        return None
    mean, (tx, ty), _ = _line(stretch)
    along = (stretch - nearest) @ np.array([tx, ty])
    halves = [_line(half) for half in (stretch[along <= 0.0], stretch[along >= 0.0])]
    if all(span >= HALF_SPAN_M for _, _, span in halves):
        (_, a, _), (_, b, _) = halves
        if abs(a[0] * b[0] + a[1] * b[1]) < math.cos(math.radians(CORNER_DEG)):
            raise Corner
    nx, ny = -ty, tx
    side = float(np.dot(centre - mean, (nx, ny)))
    if side < 0:
        nx, ny, side = -nx, -ny, -side
    if side > within:
        return None
    return WallStretch(side, (nx, ny), (tx, ty), (float(mean[0]), float(mean[1])))


ROBOT_CLEAR_M = 0.10
"""A robot's centre is never nearer a wall than its radius (6 cm), and the camera sees the
floor from about 0.1 m ahead: a wall line nearer the robot than this is a bad fit."""
NEAR_M = 0.5
"""A wall is taken to be near a point when a foot seen of it is this close: far enough to
catch a point drifted well behind the wall, by half a metre, near
enough that the line fitted there is the wall the point lies at, not the next one."""


def moved_inside(
    feet: npt.NDArray[np.float64],
    point: tuple[float, float],
    robot: tuple[float, float],
    margin: float,
) -> tuple[float, float] | None:
    """Where `point` must go to lie `margin` inside the wall seen near it, on the robot's
    side; None if it already does, or no straight wall is seen near it.

    The robot stands inside the arena, so a point on the far side of a wall line from
    the robot lies behind that wall.  A line that passes within ROBOT_CLEAR_M of the robot
    is no wall it saw, and says nothing: its feet scatter (far rows), its direction is
    off, and the side the robot is on is a guess, so moving a point by it can put the
    point behind a real wall (docs/decisions.md, "A cluster point stays off the walls the
    robot sees")."""
    try:
        stretch = wall_behind(feet, point, NEAR_M)
    except Corner:
        return None
    if stretch is None:
        return None
    robot_gap = stretch.gap_of(*robot)
    if abs(robot_gap) < ROBOT_CLEAR_M:
        return None
    n = np.asarray(stretch.normal)
    inside = stretch.gap
    if robot_gap < 0.0:  # the robot is on the other side: the point is behind
        n, inside = -n, -inside
    if inside >= margin:
        return None
    x, y = np.asarray(point) + (margin - inside) * n
    return float(x), float(y)


def _line(
    points: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], tuple[float, float], float]:
    """Least-squares line through points: a point on it, its unit direction, and the points'
    extent along it."""
    mean = points.mean(axis=0)
    if len(points) < 2:
        return mean, (1.0, 0.0), 0.0
    _, _, axes = np.linalg.svd(points - mean, full_matrices=False)
    along = (points - mean) @ axes[0]
    return mean, (float(axes[0][0]), float(axes[0][1])), float(np.ptp(along))


ROOM_M = 0.20
"""A cube whose centre is nearer a wall than this has no room behind it for the go-round
of 6.2.3: circling at one robot length, the robot would need 0.21 m."""
LANE_M = 0.07
"""The robot's centre keeps this far off the wall: its radius and a margin."""
FLUSH_M = LANE_M + 0.015
"""A cube whose centre is nearer a wall than this cannot be pushed off it: the robot,
kept LANE_M off the wall, would meet it on or beyond its centre line, and a round robot
moves a cube along the line between their centres (docs/decisions.md)."""
START_M = 0.20
"""The robot starts a push leg this far from the cube's centre, facing it: room for the
cube's position and the wall's direction to be a few centimetres and degrees off."""
MAX_OFF_WALL_DEG = 35.0
LEG_M = 0.30
"""A push leg drives the cube this far; then the robot sights the cube again and takes its
gap from the wall line it saw at first."""
CLEAR_OF_WALL_M = ROOM_M + 0.05
"""Legs go on until the cube is this far out, with room behind it for steps 4 to 9 of
6.2.3 (a margin past ROOM_M, so that it is not taken for a wall cube again)."""
SWING_M = 0.15
"""The robot reaches its start from this much farther out, so as not to sweep the wall."""
DETOUR_M = 0.30
CLEAR_M = 0.13
"""A leg passing nearer the cube's centre than this might hit it (robot radius plus half a
cube diagonal, and a margin for errors): the route goes out by DETOUR_M first."""


AHEAD_LANE_M = 0.06
"""A wall foot this near the line a pushed cube's centre travels is in its way: half a
cube's diagonal and a margin.  The wall the cube is pushed along stays farther off, at
the cube's gap (at least FLUSH_M) or more, as the leg leaves it."""
AHEAD_MARGIN_M = 0.05
"""Room left between the cube's front at the leg's end and a wall past it."""
AHEAD_FEET = 3
"""Feet in the way for a wall to be ahead: noise scatters single feet by centimetres, a
wall across the path shows one foot per column."""


def wall_ahead(
    feet: npt.NDArray[np.float64],
    cube: tuple[float, float],
    heading: tuple[float, float],
    leg: float,
) -> bool:
    """Whether pushing the cube `leg` metres along unit `heading` would take it into a wall
    seen (`feet` in the frame of `cube`): the next wall, near a corner."""
    rel = np.asarray(feet, dtype=np.float64).reshape(-1, 2) - np.asarray(cube)
    u = np.asarray(heading, dtype=np.float64)
    along = rel @ u
    across = np.abs(rel @ np.array([-u[1], u[0]]))
    ahead = (along > CUBE_HALF_M) & (along <= leg + CUBE_HALF_M + AHEAD_MARGIN_M)
    return int(np.count_nonzero(ahead & (across < AHEAD_LANE_M))) >= AHEAD_FEET


@dataclass(frozen=True)
class AlongWall:
    """One leg of chapter 8's push of a cube off a wall: where to drive, then how far."""

    waypoints: tuple[tuple[float, float], ...]
    """Points to drive to in turn; the last is START_M from the cube, on its wall side."""
    leg: float | None
    """How far to push the cube, straight on from the start; None: the target is not
    farther out than the cube will be, and the cube is pushed along the wall to it."""


def plan_along_wall(
    robot: tuple[float, float],
    cube: tuple[float, float],
    wall: WallStretch,
    target: tuple[float, float],
) -> AlongWall:
    """Plan a leg of the push of a cube near `wall` towards `target`.

    A round robot moves a cube along the line through both centres, so it can only
    push a cube off a wall from nearer the wall than the cube's centre: from behind it
    along the wall, on the side away from the target, LANE_M off the wall.  The line from
    there through the cube leaves the wall at up to MAX_OFF_WALL_DEG; a cube close to the
    wall goes off it at a shallow angle first and at a steeper one in the next leg."""
    c, n, t = np.asarray(cube), np.asarray(wall.normal), np.asarray(wall.tangent)
    to_target = np.asarray(target) - c
    u = t if float(t @ to_target) >= 0.0 else -t
    rise = min(math.sin(math.radians(MAX_OFF_WALL_DEG)), (wall.gap - LANE_M) / START_M)
    off = math.asin(max(0.0, rise))
    start = c - START_M * (math.cos(off) * u + math.sin(off) * n)
    swing = start + SWING_M * n
    route = [swing, start]
    legs = zip((np.asarray(robot), *route), route, strict=False)
    if any(in_the_way(a, b, c) for a, b in legs):
        route.insert(0, c + DETOUR_M * n)
    far_out = float(to_target @ n) > CLEAR_OF_WALL_M - wall.gap
    return AlongWall(tuple((float(p[0]), float(p[1])) for p in route), LEG_M if far_out else None)


def in_the_way(a: npt.ArrayLike, b: npt.ArrayLike, cube: npt.ArrayLike) -> bool:
    """Whether a robot driving straight from `a` to `b` might hit a cube centred at `cube`:
    the cube lies nearer than CLEAR_M to that segment."""
    a, b, point = (np.asarray(v, dtype=np.float64) for v in (a, b, cube))
    ab = b - a
    length2 = float(ab @ ab)
    k = 0.0 if length2 == 0.0 else min(1.0, max(0.0, float((point - a) @ ab) / length2))
    return float(np.hypot(*(a + k * ab - point))) < CLEAR_M
