"""Pinhole renderer for the robot camera: an RGB frame of floor, boxes and cylinders.

The EyeBot camera sits at a fixed height with a fixed downward tilt (thesis figure 10), so the
image row at which an object meets the floor gives its distance; `floor_row` is that relation in
closed form.

A frame costs what is in view, not pixels x objects.  The floor and sky depend only on each
pixel's ray, never on the pose, so they are one cached image per camera.  Objects outside the
view pyramid are culled.  The front faces of the remaining boxes are clipped to a near plane,
projected, scan converted and filled flat-shaded; a robot body (a cylinder: curved outline,
shade varying across its side) is ray cast over the pixels of its own image bounding box only.
A pixel shows a surface when the ray through its centre meets it, as in a ray caster, so that
a cube's lowest row and its run of pixels there, which the robots read distances from, come
out exactly.  Visibility is a painter's algorithm: the arena border first (from inside a convex
arena it hides nothing), then the objects in an order in which nothing is drawn after an object
in front of it.  Camera noise is a window into a seeded bank of noise frames, picked with two
draws from the robot's generator.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import cv2
import numpy as np

from world.model import FLOOR_RGB, WALL_RGB, CameraModel
from world.physics import WALL_RADIUS

_EPS_T = 1e-9
"""Smallest ray parameter counted as a hit, so a surface through the optical centre is not seen."""
_TINY = 1e-12
"""Guards the division by a ray's squared horizontal length (zero for a vertical ray)."""
_BIG = 1e12
"""Cap on 1 / (ray component): a ray parallel to a slab gets a finite, huge entry parameter."""
_LAMP_NORM = math.hypot(-0.3, 0.3, 0.9)
_LAMP = (-0.3 / _LAMP_NORM, 0.3 / _LAMP_NORM, 0.9 / _LAMP_NORM)
"""Unit direction towards the light as (forward, left, up) in the robot frame: a lamp above,
behind and left of the camera.  Fixed to the robot, so an object's shading depends only on where
it is relative to the robot; steep, so top faces are brightest and the side faces differ."""
_AMBIENT = 0.75
"""Shade of a face turned away from the light; a lit top face gets 1.0."""
_FLOOR_FADE_PER_M = 0.25
"""Floor brightness is divided by (1 + fade * distance): a faint depth cue that adds no hue."""
_NEAR_M = 1e-3
"""Depth of the near plane that faces are clipped against before projection (walls reach behind
the camera).  Nothing solid comes this close to a camera inside its own robot's body."""
_NOISE_FRAMES = 32
_NOISE_MARGIN = 16
"""The noise bank holds 32 frames, each 16 pixels wider and taller than the image: a frame's
noise is one of 32 * 17 * 17 windows."""
_NOISE_SEED = 0x5EED_CA3E

_BOX_FACES = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7]])
"""A box's side faces 0..3 (outward along +y, -x, -y, +x of its own frame) and its top, as
corner indices: corners 0..3 go counter-clockwise round the footprint on the floor, 4..7 are
above them."""
_FOOTPRINT = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
"""Footprint corners 0..3 in units of a box's half sizes."""
_PRISM_EDGES = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
)
"""The 12 edges of a box whose corners are numbered as for `_BOX_FACES`."""


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything a camera can see, as arrays (one row per object), in world metres/radians."""

    boxes: np.ndarray
    """(M, 6) float: cx, cy, theta, half_x, half_y, height; cubes and walls standing on z=0."""
    box_rgb: np.ndarray
    """(M, 3) uint8."""
    cylinders: np.ndarray
    """(K, 4) float: cx, cy, radius, height; robot bodies standing on z=0."""
    cylinder_rgb: np.ndarray
    """(K, 3) uint8."""
    floor_rgb: tuple[int, int, int] = FLOOR_RGB
    sky_rgb: tuple[int, int, int] = (40, 40, 60)
    """Seen by rays that hit nothing (not reached in a walled arena with a down-tilted camera)."""
    arena: tuple[float, float, float] | None = None
    """(width, height, wall_height) of a border of walls round [0, width] x [0, height], each
    `world.physics.WALL_RADIUS` thick outside it, or None.  It is drawn before everything else,
    which is right for a camera inside the arena, so boxes and cylinders must lie inside it."""
    arena_rgb: tuple[int, int, int] = WALL_RGB

    def __post_init__(self) -> None:
        """Reject mis-shaped arrays here, where the mistake is made, not deep inside `render`."""
        m, k = len(self.boxes), len(self.cylinders)
        expected = {"boxes": (m, 6), "box_rgb": (m, 3), "cylinders": (k, 4), "cylinder_rgb": (k, 3)}
        for name, shape in expected.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"Scene.{name} has shape {np.shape(getattr(self, name))}, expected {shape}"
                )

    def with_boxes_of(self, other: Scene) -> Scene:
        """This scene, taking over the box work `other` did if their boxes are the same: the
        cubes lie still between most steps."""
        if (
            self.arena == other.arena
            and np.array_equal(self.boxes, other.boxes)
            and np.array_equal(self.box_rgb, other.box_rgb)
        ):
            self.__dict__["_boxes"] = other._boxes
        return self

    @cached_property
    def _boxes(self) -> _Boxes:
        """What every camera needs of the boxes and the border, worked out once per scene:
        one scene serves every robot in a physics step."""
        return _Boxes(self)


def camera_pose(
    camera: CameraModel, x: float, y: float, theta: float
) -> tuple[float, float, float]:
    """World position (cx, cy, cz) of the camera's optical centre for a robot body at (x, y, theta).

    The camera is forward_offset_m ahead of the body centre, mount_height_m above the floor.
    """
    return (
        x + camera.forward_offset_m * math.cos(theta),
        y + camera.forward_offset_m * math.sin(theta),
        camera.mount_height_m,
    )


def floor_row(camera: CameraModel, forward_m: float) -> float:
    """Exact (fractional) image row of a floor point `forward_m` ahead of the CAMERA, lateral 0.

    Rows grow downward and pixel r spans [r, r + 1).  A point below the bottom edge gives a value
    >= height; a point behind the image plane gives inf.  Used by tests and by calibration.
    """
    tilt = math.radians(camera.tilt_down_deg)
    h = camera.mount_height_m
    depth = forward_m * math.cos(tilt) + h * math.sin(tilt)
    if depth <= 0.0:
        return math.inf
    down = h * math.cos(tilt) - forward_m * math.sin(tilt)
    return camera.height / 2.0 + camera.focal_px * down / depth


def render(
    camera: CameraModel,
    x: float,
    y: float,
    theta: float,
    scene: Scene,
    noise_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Return a (camera.height, camera.width, 3) uint8 RGB image; row 0 is the top of the image.

    Only surfaces facing the camera are seen, and a cylinder whose footprint contains the camera
    is the body carrying it, so it is never drawn: one scene can serve every robot's camera.
    """
    if not (math.isfinite(noise_sigma) and noise_sigma >= 0.0):
        raise ValueError(f"noise_sigma must be finite and >= 0, not {noise_sigma}")
    if noise_sigma > 0.0 and rng is None:
        raise ValueError("camera noise needs an rng (noise_sigma > 0 and rng is None)")
    view = _View(camera, x, y, theta)
    boxes = scene._boxes
    image = _floor_image(camera, scene.floor_rgb, scene.sky_rgb).copy()
    raster = _Raster(view, boxes)
    items = raster.items(boxes) + _cylinder_items(view, scene)
    raster.paint(image, -1)
    for item in _draw_order(items, view.origin[:2]):
        item.paint(image, view, scene)
    if noise_sigma > 0.0 and rng is not None:
        image = _add_noise(image, _noise_bank(camera, noise_sigma), rng)
    return image


class _View:
    """One camera pose: the world-to-image projection, the lamp, and culling."""

    def __init__(self, camera: CameraModel, x: float, y: float, theta: float) -> None:
        self.camera = camera
        self.origin = camera_pose(camera, x, y, theta)
        self.theta = theta
        self.position = np.array(self.origin)
        c, s = math.cos(theta), math.sin(theta)
        tilt = math.radians(camera.tilt_down_deg)
        ct, st = math.cos(tilt), math.sin(tilt)
        # Camera axes in world coordinates, as in `_camera_frame_rays`: right is -left, depth
        # (the optical axis) is forward*cos(tilt) - up*sin(tilt), down completes them.
        right, down, depth = (s, -c, 0.0), (-st * c, -st * s, -ct), (ct * c, ct * s, -st)
        self.axes = np.array([right, down, depth])
        f, u0, v0 = camera.focal_px, camera.width / 2.0 - 0.5, camera.height / 2.0 - 0.5
        self.principal = np.array([[f, 0.0, u0], [0.0, f, v0], [0.0, 0.0, 1.0]])
        """Camera coordinates to homogeneous image coordinates, pixel centres on whole numbers
        (cv2's convention)."""
        self.projection = np.array(
            [
                [f * r + u0 * d, f * w + v0 * d, d]
                for r, w, d in zip(right, down, depth, strict=True)
            ]
        )
        """(world point - camera) @ projection: homogeneous image coordinates."""
        self.lamp = (c * _LAMP[0] - s * _LAMP[1], s * _LAMP[0] + c * _LAMP[1])
        forward, left, up = _frustum_normals_list(camera)
        self.frustum = np.array(
            [
                [c * a - s * b for a, b in zip(forward, left, strict=True)],
                [s * a + c * b for a, b in zip(forward, left, strict=True)],
                up,
            ]
        )
        """(3, 4) inward normals of the view pyramid's sides in the world: a point p is in view
        if (p - camera) @ frustum >= 0 in every column."""

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points as (..., 3) camera coordinates (right, down, depth)."""
        return np.asarray((points - self.position) @ self.axes.T)

    def in_view(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Mask of the bounding spheres that reach into the view pyramid: conservative, it never
        drops a visible object."""
        return np.asarray(np.minimum.reduce((centres - self.position) @ self.frustum, 1) >= -radii)

    def in_wedge(
        self, a: tuple[float, float], b: tuple[float, float]
    ) -> tuple[float, float] | None:
        """The part [s0, s1] of the floor segment a + s (b - a), 0 <= s <= 1, that lies in the
        horizontal wedge holding the view pyramid, or None if none does."""
        ox, oy, _ = self.origin
        c, s = math.cos(self.theta), math.sin(self.theta)
        slope = _wedge_slope(self.camera)
        if math.isinf(slope):
            return 0.0, 1.0
        low, high = 0.0, 1.0
        ends = []
        for x, y in (a, b):
            forward, left = (x - ox) * c + (y - oy) * s, (y - oy) * c - (x - ox) * s
            ends.append((left - slope * forward, -left - slope * forward))
        # Inside where both left - slope * forward and -left - slope * forward are <= 0.
        for side in (0, 1):
            at_a, at_b = ends[0][side], ends[1][side]
            if at_a > 0.0 and at_b > 0.0:
                return None
            if at_a > 0.0:
                low = max(low, at_a / (at_a - at_b))
            elif at_b > 0.0:
                high = min(high, at_a / (at_a - at_b))
        return (low, high) if low < high else None


class _Boxes:
    """A scene's boxes and border in the forms the renderer uses, independent of the camera.

    Every face that could be drawn is in one table: each box's four sides and top, then the
    arena border's inner faces and tops.  A face is seen from the camera if it is in front of
    its plane, normal . camera > offset, which is the same test for all of them.
    """

    def __init__(self, scene: Scene) -> None:
        boxes = scene.boxes
        m = len(boxes)
        cx, cy, theta, half_x, half_y, height = boxes.T
        self.centres = np.stack([cx, cy, height / 2.0], axis=1)
        self.radii = np.hypot(np.hypot(half_x, half_y), height / 2.0)
        """Bounding spheres, for culling."""
        c, s = np.cos(theta), np.sin(theta)
        local = _FOOTPRINT * np.stack([half_x, half_y], axis=1)[:, None]
        footprint = np.stack(
            [
                cx[:, None] + c[:, None] * local[..., 0] - s[:, None] * local[..., 1],
                cy[:, None] + s[:, None] * local[..., 0] + c[:, None] * local[..., 1],
            ],
            axis=-1,
        )
        solid = np.concatenate(
            [
                np.concatenate([footprint, np.zeros((m, 4, 1))], axis=2),
                np.concatenate([footprint, np.repeat(height[:, None, None], 4, axis=1)], axis=2),
            ],
            axis=1,
        )
        # Outward normals of sides 0..3 and the top; a side is seen if normal . camera >
        # normal . centre + half size, the top if the camera is higher.
        zero, one = np.zeros(m), np.ones(m)
        plane = np.stack(
            [[-s, c, zero], [-c, -s, zero], [s, -c, zero], [c, s, zero], [zero, zero, one]]
        )
        halves = np.stack([half_y, half_x, half_y, half_x])
        offset = np.concatenate(
            [np.einsum("kdm,dm->km", plane[:4, :2], boxes[:, :2].T) + halves, [height]]
        )
        # Face shades use the normals the ray caster computes, from float32 angles.
        c32, s32 = np.cos(theta.astype(np.float32)), np.sin(theta.astype(np.float32))
        normals32 = np.stack([[-s32, c32], [-c32, -s32], [s32, -c32], [c32, s32], [c32, s32]])
        corners = [solid[:, _BOX_FACES].reshape(-1, 4, 3)]
        planes = [np.moveaxis(plane, 2, 0).reshape(-1, 3)]
        offsets = [offset.T.ravel()]
        shade_normals = [np.moveaxis(normals32, 2, 0).reshape(-1, 2)]
        top = [np.tile([False] * 4 + [True], m)]
        rgb = [np.repeat(scene.box_rgb.astype(np.float64), 5, axis=0)]
        owner = [np.repeat(np.arange(m), 5)]
        self.arena = scene.arena
        self.border = 5 * m
        """Index of the border's first face in the table."""
        if scene.arena is not None:
            b_corners, b_planes, b_offsets = _border(scene.arena)
            corners.append(b_corners)
            planes.append(b_planes)
            offsets.append(b_offsets)
            shade_normals.append(b_planes[:, :2].astype(np.float32))
            top.append(np.array([False] * 4 + [True] * 4))
            rgb.append(np.tile(np.asarray(scene.arena_rgb, dtype=np.float64), (8, 1)))
            owner.append(np.full(8, -1))
        self.face_corners = np.concatenate(corners)
        """(N, 4, 3) world corners, counter-clockwise round the outward normal."""
        self.face_planes = np.concatenate(planes)
        self.face_offsets = np.concatenate(offsets)
        self.face_normals32 = np.concatenate(shade_normals)
        """(N, 2) float32 horizontal normals of the sides, for shading."""
        self.face_top = np.concatenate(top)
        self.face_rgb = np.concatenate(rgb)
        self.face_owner = np.concatenate(owner)
        """(N,) index of the box a face belongs to, -1 for the border."""
        self.footprints = [
            _Footprint(tuple(map(tuple, f)), (x, y), 0.0)
            for f, x, y in zip(footprint.tolist(), cx.tolist(), cy.tolist(), strict=True)
        ]


@lru_cache(maxsize=16)
def _border_walls(arena: tuple[float, float, float]) -> tuple[tuple[tuple[float, float], ...], ...]:
    """The border walls' inner faces on the floor, each only as long as the arena's side (so
    neighbours do not overlap at the corners): its two ends, ordered so that the face is
    counter-clockwise round its normal, and that normal, facing into the arena."""
    w, h, _ = arena
    return (
        ((w, 0.0), (0.0, 0.0), (0.0, 1.0)),
        ((0.0, h), (w, h), (0.0, -1.0)),
        ((0.0, 0.0), (0.0, h), (1.0, 0.0)),
        ((w, h), (w, 0.0), (-1.0, 0.0)),
    )


def _border(arena: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The border walls' inner faces, then their tops: (8, 4, 3) world corners
    counter-clockwise round the normal facing the arena or up, (8, 3) those normals, (8,) their
    planes' offsets."""
    w, h, wall = arena
    t = WALL_RADIUS
    inner = _border_walls(arena)
    tops = [(-t, -t, w + t, 0.0), (-t, h, w + t, h + t), (-t, 0.0, 0.0, h), (w, 0.0, w + t, h)]
    corners = [_wall_quad(a, b, wall) for a, b, _ in inner] + [
        [[xa, ya, wall], [xb, ya, wall], [xb, yb, wall], [xa, yb, wall]] for xa, ya, xb, yb in tops
    ]
    planes = [[nx, ny, 0.0] for _, _, (nx, ny) in inner] + [[0.0, 0.0, 1.0]] * 4
    offsets = [nx * x + ny * y for (x, y), _, (nx, ny) in inner] + [wall] * 4
    return np.array(corners), np.array(planes), np.array(offsets)


def _border_in_view(view: _View, arena: tuple[float, float, float]) -> dict[int, list[list[float]]]:
    """The border walls' inner faces cut down to the part in the view's horizontal wedge, by
    wall (as numbered by `_border_walls`); walls out of view are left out.  Cut so, they are
    in front of the camera unless it is within a few centimetres of them, and need no
    clipping to the near plane."""
    out = {}
    for k, ((x0, y0), (x1, y1), _) in enumerate(_border_walls(arena)):
        part = view.in_wedge((x0, y0), (x1, y1))
        if part is not None:
            a, b = part
            out[k] = _wall_quad(
                (x0 + a * (x1 - x0), y0 + a * (y1 - y0)),
                (x0 + b * (x1 - x0), y0 + b * (y1 - y0)),
                arena[2],
            )
    return out


def _wall_quad(a: tuple[float, float], b: tuple[float, float], height: float) -> list[list[float]]:
    """Corners of the vertical face from a to b on the floor, `height` high."""
    return [[a[0], a[1], 0.0], [b[0], b[1], 0.0], [b[0], b[1], height], [a[0], a[1], height]]


@lru_cache(maxsize=16)
def _floor_image(
    camera: CameraModel, floor_rgb: tuple[int, int, int], sky_rgb: tuple[int, int, int]
) -> np.ndarray:
    """The frame with no objects: faded floor where a pixel's ray points down, sky elsewhere.

    A unit ray meets the floor at mount_height / -ray_z whatever the robot's pose, so this is
    computed once per camera (read-only, so no caller can corrupt the cache).
    """
    dz = _camera_rays(camera)[2]
    with np.errstate(divide="ignore"):
        t = np.where(dz < 0.0, np.float64(camera.mount_height_m) / -dz, np.inf).astype(np.float32)
    colour = np.asarray(floor_rgb, dtype=np.float32) / (1.0 + _FLOOR_FADE_PER_M * t)[:, None]
    colour[np.isinf(t)] = sky_rgb
    image = np.clip(np.rint(colour), 0.0, 255.0).astype(np.uint8)
    image = image.reshape(camera.height, camera.width, 3)
    image.setflags(write=False)
    return image


def _camera_frame_rays(camera: CameraModel, right: np.ndarray, down: np.ndarray) -> np.ndarray:
    """(3, n) rays, not normalised, through image points offset (right, down) pixels from the
    principal point, as (forward, left, up) for a robot facing world +x."""
    tilt = math.radians(camera.tilt_down_deg)
    f = camera.focal_px
    return np.stack(
        [
            f * math.cos(tilt) - down * math.sin(tilt),
            -right,
            -f * math.sin(tilt) - down * math.cos(tilt),
        ]
    )


@lru_cache(maxsize=16)
def _camera_rays(camera: CameraModel) -> np.ndarray:
    """(3, N) float32 unit ray per pixel centre (row-major), in the frame of `_camera_frame_rays`;
    cached per camera model and read-only."""
    rows, cols = np.mgrid[0 : camera.height, 0 : camera.width]
    rays = _camera_frame_rays(
        camera, cols.ravel() + 0.5 - camera.width / 2.0, rows.ravel() + 0.5 - camera.height / 2.0
    )
    rays = (rays / np.linalg.norm(rays, axis=0)).astype(np.float32)
    rays.setflags(write=False)
    return rays


@lru_cache(maxsize=16)
def _frustum_normals(camera: CameraModel) -> np.ndarray:
    """(4, 3) inward unit normals of the view pyramid's side planes (through the image edges)."""
    half_w, half_h = camera.width / 2.0, camera.height / 2.0
    corners = _camera_frame_rays(
        camera,
        np.array([-half_w, half_w, half_w, -half_w]),
        np.array([-half_h, -half_h, half_h, half_h]),
    ).T
    normals = np.cross(corners, np.roll(corners, -1, axis=0))
    axis = _camera_frame_rays(camera, np.zeros(1), np.zeros(1))[:, 0]
    normals *= np.sign(normals @ axis)[:, None]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals.setflags(write=False)
    return normals


@lru_cache(maxsize=16)
def _frustum_normals_list(camera: CameraModel) -> list[list[float]]:
    """`_frustum_normals` as the lists of their forward, left and up components."""
    return list(_frustum_normals(camera).T.tolist())


@lru_cache(maxsize=16)
def _wedge_slope(camera: CameraModel) -> float:
    """tan of the largest horizontal angle between the robot's heading and a pixel ray, a
    little widened: |left| <= slope * forward holds everywhere in the view pyramid.  The image
    corners lean out farthest; inf if a corner ray does not point forward."""
    half_w, half_h = camera.width / 2.0, camera.height / 2.0
    forward, left, _ = _camera_frame_rays(
        camera, np.array([half_w, half_w]), np.array([-half_h, half_h])
    )
    if forward.min() <= 0.0:
        return math.inf
    return math.tan(math.atan(float((np.abs(left) / forward).max())) + math.radians(1.0))


def _side_shade(nx: np.ndarray, ny: np.ndarray, lamp: tuple[float, float]) -> np.ndarray:
    """Lambert-like brightness in [_AMBIENT, 1) of a vertical face with unit normal (nx, ny).

    `lamp` is the world xy part of the unit lamp direction.  Scaled so that a top face would get
    exactly 1; it multiplies all three channels alike, so shading changes brightness, never hue.
    """
    lit = (nx * lamp[0] + ny * lamp[1]) / _LAMP[2]
    return np.asarray(_AMBIENT + (1.0 - _AMBIENT) * np.minimum(np.maximum(lit, 0.0), 1.0))


def _invert(d: np.ndarray) -> np.ndarray:
    """Replace d by 1 / d in place, kept finite where d is zero (a parallel ray gets a huge t)."""
    with np.errstate(divide="ignore"):
        np.divide(1.0, d, out=d)
    return np.clip(d, -_BIG, _BIG, out=d)


# box faces -------------------------------------------------------------------------------------
class _Raster:
    """Scan conversion of all the faces of a frame at once.

    Pixel (col, row) shows a face if its centre lies inside the face's image, as in a ray
    caster.  cv2.fillConvexPoly is not given the faces themselves: it fills every pixel whose
    centre is within about half a pixel of the polygon (it rounds each row's ends from vertices
    snapped to rows, and also draws the outline), which moved a cube's bottom run by a pixel
    in a quarter of arena frames even with the polygon shrunk to compensate.  Each row's first
    and last pixel inside a face is computed here instead, and cv2 fills the staircase polygon
    through those pixel centres, with steps along rows and columns, which it fills exactly.
    Rows that share no column with the next one (a sliver thinner than a pixel) start a new
    staircase.
    """

    def __init__(self, view: _View, geometry: _Boxes) -> None:
        camera = view.camera
        width, height = camera.width, camera.height
        self.runs: dict[int, list[tuple[tuple[int, int, int], np.ndarray]]] = {}
        """Per owner (-1 for the border), its faces' staircases: (colour, vertices)."""
        self.bounds: dict[int, tuple[float, float, float, float]] = {}
        """Per owner, an image box (col0, row0, col1, row1) holding its faces."""
        seen = view.in_view(geometry.centres, geometry.radii)
        facing = geometry.face_planes @ view.position > geometry.face_offsets
        facing &= np.concatenate((seen, [True]))[geometry.face_owner]
        walls = {}
        if geometry.arena is not None:
            walls = _border_in_view(view, geometry.arena)
            for k in range(4):
                facing[geometry.border + k] &= k in walls
        chosen = facing.nonzero()[0]
        if len(chosen) == 0:
            return
        owners = geometry.face_owner[chosen].tolist()
        normals = geometry.face_normals32[chosen]
        shade = np.where(
            geometry.face_top[chosen], 1.0, _side_shade(normals[:, 0], normals[:, 1], view.lamp)
        )
        rgb = np.rint(geometry.face_rgb[chosen] * shade[:, None]).astype(np.int64).tolist()
        colours = list(map(tuple, rgb))
        corners = geometry.face_corners[chosen]
        if walls:
            where = {f: i for i, f in enumerate(chosen.tolist()) if f >= geometry.border}
            for k, quad in walls.items():
                if geometry.border + k in where:
                    corners[where[geometry.border + k]] = quad
        xy = _image_polygons(view, corners)
        k, n = xy.shape[1:]
        x, y = xy
        ex, ey = xy[:, _NEXT[k]] - xy
        # Faces are wound counter-clockwise round their outward normals, so a face in front
        # of the camera is clockwise in the image (rows grow downward): its inside is right of
        # each edge.  A row's run is bounded on the left by the edges going down (ey > 0), on
        # the right by those going up, where the edge's line crosses the row; level edges
        # bound only the rows, which are already those the face spans.  Per face and edge:
        # the line's columns per row, and its column at row 0 as a left bound and, negated, as
        # a right bound (-inf for edges that are not that bound).
        edges = np.empty((3, k, n))
        np.divide(ex, ey + (ey == 0.0), out=edges[0])
        crossing = (x - edges[0] * y) * _SIGNS
        edges[1:] = np.where(np.sign(ey) == _SIGNS, crossing, -np.inf)
        # One entry per face and image row it spans.
        counts, shifts = [], []
        total = 0
        low, high = np.minimum.reduce(xy, 1).tolist(), np.maximum.reduce(xy, 1).tolist()
        for owner, left, top, right, bottom in zip(owners, *low, *high, strict=True):
            first = max(math.ceil(top), 0)
            count = max(min(math.floor(bottom), height - 1) - first + 1, 0)
            counts.append(count)
            shifts.append(first - total)
            total += count
            if count:
                known = self.bounds.get(owner)
                box = (left, top, right, bottom)
                self.bounds[owner] = box if known is None else _union(known, box)
        if total == 0:
            return
        face = np.arange(n).repeat(counts)
        row = np.arange(total) + np.array(shifts).repeat(counts)
        # The left bound is the largest left crossing, the right one the smallest right
        # crossing, taken as minus the largest of the negated ones.
        per_row = edges[:, :, face]
        bounds = (per_row[0] * row) * _SIGNS + per_row[1:]
        columns = np.ceil(np.maximum.reduce(bounds, 1))
        floor, ceiling = _end_limits(width)
        np.minimum(np.maximum(columns, floor), ceiling, out=columns)
        ends = columns.astype(np.int32) * _INT_SIGNS
        lo, hi = ends
        lo_next, hi_next = np.concatenate((ends[:, 1:], ends[:, :1]), axis=1)
        # Staircase vertices, three per row and side: the row's end, then the step to the next
        # row's end along the inside of both rows (across on this row, then down, for an end
        # moving inward; down, then across on the next row, for one moving outward).  The
        # right ends are listed top down too, and reversed per staircase.
        stairs = np.empty((2, total, 3, 2), dtype=np.int32)
        stairs[..., 1] = row[:, None] + _STEP_DOWN
        stairs[:, :, 0, 0] = ends
        np.maximum(lo, lo_next, out=stairs[0, :, 1, 0])
        np.minimum(hi, hi_next, out=stairs[1, :, 1, 0])
        stairs[:, :, 2, 0] = stairs[:, :, 1, 0]
        left_ends, right_ends = stairs.reshape(2, -1, 2)
        # A staircase runs over consecutive rows of a face that have pixels and share a column.
        filled = lo <= hi
        joined = filled & (lo_next <= hi) & (lo <= hi_next)
        joined[:-1] &= (face[:-1] == face[1:]) & filled[1:]
        joined[-1] = False
        ends_at = (filled & ~joined).nonzero()[0].tolist()
        starts_at = (filled & ~np.concatenate(([False], joined[:-1]))).nonzero()[0].tolist()
        face_list = face.tolist()
        for a, b in zip(starts_at, ends_at, strict=True):
            f = face_list[a]
            polygon = np.concatenate(
                (left_ends[3 * a : 3 * b + 1], right_ends[3 * a : 3 * b + 1][::-1])
            )
            self.runs.setdefault(owners[f], []).append((colours[f], polygon))

    def items(self, geometry: _Boxes) -> list[_Item]:
        """The boxes with pixels to fill."""
        return [
            _Item(geometry.footprints[owner], self.bounds[owner], runs=runs)
            for owner, runs in self.runs.items()
            if owner >= 0
        ]

    def paint(self, image: np.ndarray, owner: int) -> None:
        for rgb, stairs in self.runs.get(owner, ()):
            cv2.fillConvexPoly(image, stairs, rgb)


def _union(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


_NEXT = {4: np.array([1, 2, 3, 0]), 5: np.array([1, 2, 3, 4, 0])}
_SIGNS = np.array([1.0, -1.0])[:, None, None]
_INT_SIGNS = np.array([[1], [-1]], dtype=np.int32)
_STEP_DOWN = np.array([0, 0, 1], dtype=np.int32)


@lru_cache(maxsize=16)
def _end_limits(width: int) -> tuple[np.ndarray, np.ndarray]:
    """Clamps of a row's (first column, -last column): the first in 0..width, the last in
    -1..width - 1, so that first > last still marks a row without pixels."""
    return np.array([[0.0], [1.0 - width]]), np.array([[float(width)], [1.0]])


def _image_polygons(view: _View, corners: np.ndarray) -> np.ndarray:
    """(2, k, F) image columns and rows of (F, 4, 3) world convex quadrilaterals, clipped
    to the near plane first; k is 5 if any needed clipping (shorter ones repeat their last
    vertex), and a face wholly behind the near plane becomes a point above the image, covering
    no pixel."""
    image = (corners - view.position) @ view.projection
    depth = image[..., 2]
    cut = (np.minimum.reduce(depth, 1) < _NEAR_M).nonzero()[0].tolist()
    gone = []
    if cut:
        camera = view.to_camera(corners)
        clipped = np.concatenate([camera, camera[:, 3:]], axis=1)
        for i in cut:
            kept = _clip_near(camera[i].tolist())
            if len(kept) >= 3:
                clipped[i] = kept + kept[-1:] * (5 - len(kept))
            else:
                clipped[i] = (0.0, 0.0, 1.0)
                gone.append(i)
        image = clipped @ view.principal.T
    image = image.T
    xy = image[:2] / image[2]
    xy[1, :, gone] = -1.0
    return xy


def _clip_near(polygon: list[list[float]]) -> list[list[float]]:
    """The part of a convex polygon (camera coordinates, in order) at depth >= _NEAR_M
    (Sutherland-Hodgman against one plane)."""
    out = []
    for p, q in zip(polygon, polygon[1:] + polygon[:1], strict=True):
        if p[2] >= _NEAR_M:
            out.append(p)
        if (p[2] >= _NEAR_M) != (q[2] >= _NEAR_M):
            t = (p[2] - _NEAR_M) / (p[2] - q[2])
            out.append([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), _NEAR_M])
    return out


# cylinders -------------------------------------------------------------------------------------
def _cylinder_items(view: _View, scene: Scene) -> list[_Item]:
    """The cylinders in view, except one whose footprint contains the camera (its own body)."""
    ox, oy, oz = view.origin
    frustum = view.frustum.T.tolist()
    items = []
    for i, (cx, cy, radius, height) in enumerate(scene.cylinders.tolist()):
        if (ox - cx) ** 2 + (oy - cy) ** 2 <= radius * radius:
            continue
        reach = -math.hypot(radius, height / 2.0)
        dx, dy, dz = cx - ox, cy - oy, height / 2.0 - oz
        if all(nx * dx + ny * dy + nz * dz >= reach for nx, ny, nz in frustum):
            bbox = _cylinder_bbox(view, cx, cy, radius, height)
            if bbox is not None:
                footprint = _Footprint((), (cx, cy), radius)
                items.append(_Item(footprint, bbox, cylinder=(i, bbox)))
    return items


def _cylinder_bbox(
    view: _View, cx: float, cy: float, radius: float, height: float
) -> tuple[int, int, int, int] | None:
    """Pixel box (col0, row0, col1, row1) holding the image of a square prism round the
    cylinder, clipped to the near plane and to the image; None if it misses the image."""
    camera = view.camera
    ox, oy, oz = view.origin
    (ax, ay, az), (bx, by, bz), (dx, dy, dz) = view.axes.tolist()
    r = radius * 1.001
    cam = []
    for z in (0.0, height):
        for px, py in ((r, r), (-r, r), (-r, -r), (r, -r)):
            wx, wy, wz = cx + px - ox, cy + py - oy, z - oz
            cam.append(
                (
                    ax * wx + ay * wy + az * wz,
                    bx * wx + by * wy + bz * wz,
                    dx * wx + dy * wy + dz * wz,
                )
            )
    points = [p for p in cam if p[2] >= _NEAR_M]
    if len(points) < 8:
        for i, j in _PRISM_EDGES:
            p, q = cam[i], cam[j]
            if (p[2] >= _NEAR_M) != (q[2] >= _NEAR_M):
                t = (p[2] - _NEAR_M) / (p[2] - q[2])
                points.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), _NEAR_M))
    if not points:
        return None
    f = camera.focal_px
    cols = [f * p[0] / p[2] for p in points]
    rows = [f * p[1] / p[2] for p in points]
    col0 = max(math.floor(min(cols) + camera.width / 2.0 - 0.5), 0)
    row0 = max(math.floor(min(rows) + camera.height / 2.0 - 0.5), 0)
    col1 = min(math.ceil(max(cols) + camera.width / 2.0 - 0.5), camera.width - 1)
    row1 = min(math.ceil(max(rows) + camera.height / 2.0 - 0.5), camera.height - 1)
    if col1 < col0 or row1 < row0:
        return None
    return col0, row0, col1, row1


def _draw_cylinder(
    image: np.ndarray, view: _View, scene: Scene, i: int, bbox: tuple[int, int, int, int]
) -> None:
    """Ray cast cylinder `i`, side and top disc, over the pixels of `bbox`, as the ray caster
    does (side entry at the smaller root, inside the height; top disc from above; per-pixel
    side shade), in float32 but in the robot's frame, where the pixel rays are fixed and all
    that depends on them alone is worked out once per camera."""
    col0, row0, col1, row1 = bbox
    block = (slice(row0, row1 + 1), slice(col0, col1 + 1))
    forward, left, up, flat, lit, below, inv_up = (a[block] for a in _robot_rays(view.camera))
    cx, cy, radius, height = scene.cylinders[i].tolist()
    c, s = math.cos(view.theta), math.sin(view.theta)
    ox, oy, oz = view.origin
    # The camera relative to the cylinder's axis, in the robot frame (forward, left).
    qf, ql = (ox - cx) * c + (oy - cy) * s, (oy - cy) * c - (ox - cx) * s
    half_b = qf * forward + ql * left
    disc = half_b * half_b - np.float32(qf * qf + ql * ql - radius * radius) * flat
    t = (np.sqrt(np.maximum(disc, 0.0)) + half_b) / -flat
    z = t * up + np.float32(oz)
    t = np.where((disc >= 0.0) & (z >= 0.0) & (z <= height) & (t > _EPS_T), t, np.inf)
    if oz > height:
        t_top = np.float32(height - oz) * inv_up
        hx, hy = t_top * forward + qf, t_top * left + ql
        on_top = (hx * hx + hy * hy <= np.float32(radius * radius)) & below & (t_top <= t)
        t = np.where(on_top, t_top, t)
    hit = np.isfinite(t)
    # Shade of the side where the ray meets it: lamp . normal, the normal being the hit point
    # less the axis over the radius, with lamp . ray (`lit`) fixed per pixel.
    dot = (t[hit] * lit[hit] + np.float32(qf * _LAMP[0] + ql * _LAMP[1])) / np.float32(
        radius * _LAMP[2]
    )
    shade = _AMBIENT + (1.0 - _AMBIENT) * np.minimum(np.maximum(dot, 0.0), 1.0)
    if oz > height:
        shade[on_top[hit]] = 1.0
    image[block][hit] = np.rint(scene.cylinder_rgb[i] * shade[:, None]).astype(np.uint8)


@lru_cache(maxsize=16)
def _robot_rays(camera: CameraModel) -> tuple[np.ndarray, ...]:
    """(height, width) float32 per pixel, for the unit ray in the robot frame: its forward,
    left and up components, its squared horizontal length, lamp . ray over the horizontal
    plane, whether it points down, and 1 / up (finite where up is 0); cached per camera and
    read-only."""
    forward, left, up = _camera_rays(camera).reshape(3, camera.height, camera.width)
    arrays = (
        forward,
        left,
        up,
        np.maximum(forward * forward + left * left, np.float32(_TINY)),
        forward * np.float32(_LAMP[0]) + left * np.float32(_LAMP[1]),
        up < 0.0,
        _invert(up.copy()),
    )
    for a in arrays:
        a.setflags(write=False)
    return arrays


# draw order ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Footprint:
    """What an object covers on the floor: a convex polygon (`corners`) or a disc (`radius`)."""

    corners: tuple[tuple[float, float], ...]
    centre: tuple[float, float]
    radius: float

    @cached_property
    def axes(self) -> list[tuple[float, float]]:
        """Unit normals of the polygon's edges, one per direction (none for a disc)."""
        out: list[tuple[float, float]] = []
        for (x0, y0), (x1, y1) in zip(
            self.corners, self.corners[1:] + self.corners[:1], strict=True
        ):
            n = math.hypot(x1 - x0, y1 - y0)
            if n == 0.0:
                continue
            ax, ay = (y0 - y1) / n, (x1 - x0) / n
            if all(abs(ax * bx + ay * by) < 1.0 - 1e-9 for bx, by in out):
                out.append((ax, ay))
        return out

    def extent(self, ax: float, ay: float) -> tuple[float, float]:
        """Smallest and largest projection onto the unit direction (ax, ay)."""
        if not self.corners:
            mid = self.centre[0] * ax + self.centre[1] * ay
            return mid - self.radius, mid + self.radius
        proj = [x * ax + y * ay for x, y in self.corners]
        return min(proj), max(proj)


@dataclass
class _Item:
    """An object in view: box faces to fill, or a cylinder to ray cast."""

    footprint: _Footprint
    bbox: tuple[float, float, float, float]
    """An image box (col0, row0, col1, row1) holding all it may cover."""
    runs: list[tuple[tuple[int, int, int], np.ndarray]] = field(default_factory=list)
    """Staircase polygons of `_Raster` to fill, with their colours."""
    cylinder: tuple[int, tuple[int, int, int, int]] | None = None
    """A cylinder's index and the pixel box (col0, row0, col1, row1) to ray cast it over."""

    def paint(self, image: np.ndarray, view: _View, scene: Scene) -> None:
        for rgb, stairs in self.runs:
            cv2.fillConvexPoly(image, stairs, rgb)
        if self.cylinder is not None:
            _draw_cylinder(image, view, scene, *self.cylinder)


def _draw_order(items: list[_Item], camera_xy: tuple[float, float]) -> list[_Item]:
    """`items` ordered so that none is drawn after an object in front of it.

    All objects are vertical prisms standing on the floor, so one hides another only if, seen
    from above, a ray from the camera meets its footprint first.  Of two disjoint convex
    footprints, the one on the camera's side of a line separating them is in front.  (Ordering
    by distance alone gets long walls wrong: a cube near a wall's far end is nearer the wall's
    centre than the camera is; it also gets cubes wrong, in 0.8 % of pairs close enough to hide
    one another.)  Only pairs whose image boxes overlap need telling apart; the rest, and
    footprints pressed into one another, are drawn far to near.
    """
    cx, cy = camera_xy
    distance = [math.hypot(i.footprint.centre[0] - cx, i.footprint.centre[1] - cy) for i in items]
    by_distance = sorted(range(len(items)), key=lambda i: -distance[i])
    rank = {i: n for n, i in enumerate(by_distance)}
    after: list[list[int]] = [[] for _ in items]
    """after[i]: the items to be drawn after item i."""
    waiting = [0] * len(items)
    for n, i in enumerate(by_distance):
        a = items[i].bbox
        for j in by_distance[n + 1 :]:
            b = items[j].bbox
            if a[0] > b[2] or b[0] > a[2] or a[1] > b[3] or b[1] > a[3]:
                continue
            front = _in_front(items[i].footprint, items[j].footprint, camera_xy)
            if front is not None:
                back, fore = (j, i) if front else (i, j)
                after[back].append(fore)
                waiting[fore] += 1
    ready = [(rank[i], i) for i in range(len(items)) if waiting[i] == 0]
    heapq.heapify(ready)
    order = []
    while ready:
        _, i = heapq.heappop(ready)
        order.append(i)
        for j in after[i]:
            waiting[j] -= 1
            if waiting[j] == 0:
                heapq.heappush(ready, (rank[j], j))
    if len(order) < len(items):  # a cycle, which disjoint convex footprints should not form
        done = set(order)
        order += [i for i in by_distance if i not in done]
    return [items[i] for i in order]


def _in_front(a: _Footprint, b: _Footprint, camera_xy: tuple[float, float]) -> bool | None:
    """True if `a` may hide `b` from the camera, False if `b` may hide `a`, None if neither can
    or the footprints overlap.  Two disjoint convex shapes have a separating line perpendicular
    to one of their edges or, for a disc, to the direction to the other's nearest point."""
    axes = a.axes + b.axes
    for disc, other in ((a, b), (b, a)):
        if not disc.corners:
            x, y = disc.centre
            points = other.corners or (other.centre,)
            px, py = min(points, key=lambda p: (p[0] - x) ** 2 + (p[1] - y) ** 2)
            n = math.hypot(px - x, py - y)
            if n > 0.0:
                axes.append(((px - x) / n, (py - y) / n))
    for ax, ay in axes:
        a_lo, a_hi = a.extent(ax, ay)
        b_lo, b_hi = b.extent(ax, ay)
        cam = camera_xy[0] * ax + camera_xy[1] * ay
        if a_hi < b_lo:
            return False if cam >= b_lo else (True if cam <= a_hi else None)
        if b_hi < a_lo:
            return True if cam >= a_lo else (False if cam <= b_hi else None)
    return None


# noise -----------------------------------------------------------------------------------------
@lru_cache(maxsize=16)
def _noise_bank(camera: CameraModel, sigma: float) -> np.ndarray:
    """(frames, height + margin, width + margin, 3) int16 rounded Gaussian noise of standard
    deviation `sigma`, the same in every run (fixed seed); read-only."""
    rng = np.random.default_rng(_NOISE_SEED)
    shape = (_NOISE_FRAMES, camera.height + _NOISE_MARGIN, camera.width + _NOISE_MARGIN, 3)
    bank = np.rint(rng.normal(0.0, sigma, shape)).astype(np.int16)
    bank.setflags(write=False)
    return bank


def _add_noise(image: np.ndarray, bank: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """`image` plus a window of the noise bank picked with `rng`, clipped to 0..255."""
    height, width = image.shape[:2]
    frame = int(rng.integers(bank.shape[0]))
    row, col = rng.integers(_NOISE_MARGIN + 1, size=2).tolist()
    noise = bank[frame, row : row + height, col : col + width]
    return np.clip(image + noise, 0, 255).astype(np.uint8)
