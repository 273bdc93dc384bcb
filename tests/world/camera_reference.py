"""The ray-casting camera renderer: the reference the rasterizer of world/camera.py is checked
against (tests/world/test_camera_agreement.py) and timed against (benchmarks/camera_bench.py).

Every pixel's ray is intersected with every object in view (objects x pixels numpy
broadcasting) and the nearest hit per pixel is kept, so it has no draw-order or pixel-coverage
rules of its own to get wrong.  It knows nothing of `Scene.arena`: `with_border_boxes` turns the
arena border into the four boxes it stood for.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import numpy as np

from world.camera import Scene
from world.model import CameraModel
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

    Only rays entering a surface from outside count, and a cylinder whose footprint contains the
    camera is the body carrying it, so it is never seen: one scene can serve every robot's camera.
    """
    if not (math.isfinite(noise_sigma) and noise_sigma >= 0.0):
        raise ValueError(f"noise_sigma must be finite and >= 0, not {noise_sigma}")
    if noise_sigma > 0.0 and rng is None:
        raise ValueError("camera noise needs an rng (noise_sigma > 0 and rng is None)")
    origin = np.array(camera_pose(camera, x, y, theta))
    rays = _world_rays(camera, theta)
    c, s = math.cos(theta), math.sin(theta)
    lamp = (c * _LAMP[0] - s * _LAMP[1], s * _LAMP[0] + c * _LAMP[1])
    boxes = _in_view(
        camera,
        origin,
        theta,
        scene.boxes,
        np.hypot(scene.boxes[:, 3], scene.boxes[:, 4]),
        scene.boxes[:, 5],
    )
    cylinders = _in_view(
        camera, origin, theta, scene.cylinders, scene.cylinders[:, 2], scene.cylinders[:, 3]
    )
    hits = [
        _hit_floor(origin, rays, scene.floor_rgb),
        _hit_boxes(origin, rays, lamp, scene.boxes[boxes], scene.box_rgb[boxes]),
        _hit_cylinders(
            origin, rays, lamp, scene.cylinders[cylinders], scene.cylinder_rgb[cylinders]
        ),
    ]
    t = np.stack([hit[0] for hit in hits])
    colours = np.stack([hit[1] for hit in hits])
    nearest = np.argmin(t, axis=0)
    pixels = np.arange(rays.shape[1])
    image = colours[nearest, pixels]
    image[np.isinf(t[nearest, pixels])] = scene.sky_rgb
    if noise_sigma > 0.0 and rng is not None:
        image += rng.normal(0.0, noise_sigma, image.shape)
    image = np.clip(np.rint(image), 0.0, 255.0).astype(np.uint8)
    return image.reshape(camera.height, camera.width, 3)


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
    """(3, N) float32 unit ray per pixel centre (row-major), in the frame of `_camera_frame_rays`.

    Cached per camera model because the rays depend only on intrinsics and tilt, not on the pose;
    read-only so no caller can corrupt the cache.  Pixels run along the last axis so that the
    objects x pixels arithmetic below has long, fast inner loops.
    """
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


def _world_rays(camera: CameraModel, theta: float) -> np.ndarray:
    """(3, N) float32 unit pixel rays in the world frame for a robot heading `theta`."""
    forward, left, up = _camera_rays(camera)
    c, s = np.float32(math.cos(theta)), np.float32(math.sin(theta))
    return np.stack([c * forward - s * left, s * forward + c * left, up])


def _in_view(
    camera: CameraModel,
    origin: np.ndarray,
    theta: float,
    objects: np.ndarray,
    flat_radius: np.ndarray,
    height: np.ndarray,
) -> np.ndarray:
    """Mask of objects whose bounding sphere reaches into the camera's view pyramid.

    Culling these before the objects x pixels work is what keeps a frame cheap: most cubes in an
    arena are beside, behind, or too low and far for the down-tilted camera.  Conservative: it
    never drops a visible object.  `flat_radius` bounds the object's footprint about its centre.
    """
    forward, left, up = _frustum_normals(camera).T
    c, s = math.cos(theta), math.sin(theta)
    normals = np.stack([c * forward - s * left, s * forward + c * left, up], axis=1)
    centres = np.stack([objects[:, 0], objects[:, 1], height / 2.0], axis=1) - origin
    radius = np.hypot(flat_radius, height / 2.0)
    return np.asarray(np.all(centres @ normals.T >= -radius[:, None], axis=1))


def _invert(d: np.ndarray) -> np.ndarray:
    """Replace d by 1 / d in place, kept finite where d is zero (a parallel ray gets a huge t)."""
    with np.errstate(divide="ignore"):
        np.divide(1.0, d, out=d)
    return np.clip(d, -_BIG, _BIG, out=d)


def _side_shade(nx: np.ndarray, ny: np.ndarray, lamp: tuple[float, float]) -> np.ndarray:
    """Lambert-like brightness in [_AMBIENT, 1) of a vertical face with unit normal (nx, ny).

    `lamp` is the world xy part of the unit lamp direction.  Scaled so that a top face would get
    exactly 1; it multiplies all three channels alike, so shading changes brightness, never hue.
    """
    lit = (nx * lamp[0] + ny * lamp[1]) / _LAMP[2]
    return np.asarray(_AMBIENT + (1.0 - _AMBIENT) * np.clip(lit, 0.0, 1.0))


def _nearest(t_all: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel (column), the smallest ray parameter over objects (rows) and its object index.

    Equality against the minimum is used instead of argmin along axis 0, which is several
    times slower in numpy for this layout.
    """
    t = t_all.min(axis=0)
    return t, np.argmax(t_all == t, axis=0)


def _hit_floor(
    origin: np.ndarray, rays: np.ndarray, rgb: tuple[int, int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the floor plane z=0 per ray (inf when looking up) and the floor colour there."""
    dz = rays[2]
    with np.errstate(divide="ignore"):
        t = np.where(dz < 0.0, origin[2] / -dz, np.inf).astype(np.float32)
    colour = np.asarray(rgb, dtype=np.float32) / (1.0 + _FLOOR_FADE_PER_M * t)[:, None]
    return t, colour


def _clip_slab(
    near: np.ndarray,
    far: np.ndarray,
    centre: np.ndarray,
    half: np.ndarray,
    inv: np.ndarray,
    mid: np.ndarray,
    span: np.ndarray,
) -> None:
    """Narrow the ray intervals [near, far] in place to the slab |s - centre| <= half.

    `inv` is 1 / (ray component along the slab axis) and `centre` the slab centre relative to the
    camera, so entry and exit are centre*inv -/+ half*|inv|.  `mid` and `span` are scratch: the
    objects x pixels work is done in a few reused buffers because faulting in fresh pages for
    every temporary costs more than the arithmetic.
    """
    np.multiply(centre, inv, out=mid)
    np.abs(inv, out=span)
    span *= half
    mid -= span
    np.maximum(near, mid, out=near)
    span *= 2.0
    mid += span
    np.minimum(far, mid, out=far)


def _hit_boxes(
    origin: np.ndarray,
    rays: np.ndarray,
    lamp: tuple[float, float],
    boxes: np.ndarray,
    rgb: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest box entry per ray (slab test in each box's frame, boxes x pixels) and its colour."""
    n = rays.shape[1]
    if len(boxes) == 0:
        return np.full(n, np.inf, dtype=np.float32), np.zeros((n, 3), dtype=np.float32)
    cx, cy, bt, half_x, half_y, height = boxes.astype(np.float32).T[:, :, None]
    cos_b, sin_b = np.cos(bt), np.sin(bt)
    # Box centre relative to the camera, in the box frame (boxes x 1).
    ox, oy = cx - np.float32(origin[0]), cy - np.float32(origin[1])
    centre_x, centre_y = ox * cos_b + oy * sin_b, -ox * sin_b + oy * cos_b
    centre_z = height / 2 - np.float32(origin[2])
    dx, dy, dz = rays
    shape = (len(boxes), n)
    near = np.full(shape, -np.inf, dtype=np.float32)
    far = np.full(shape, np.inf, dtype=np.float32)
    inv, mid, span = (np.empty(shape, dtype=np.float32) for _ in range(3))
    for centre, half, along, across in (
        (centre_x, half_x, cos_b, sin_b),
        (centre_y, half_y, -sin_b, cos_b),
    ):
        # Ray component along this box axis: along*dx + across*dy.
        np.multiply(along, dx, out=inv)
        np.multiply(across, dy, out=mid)
        inv += mid
        _invert(inv)
        _clip_slab(near, far, centre, half, inv, mid, span)
    _clip_slab(near, far, centre_z, height / 2, _invert(dz.copy()), mid, span)
    hit = near <= far
    hit &= near > _EPS_T
    near[~hit] = np.inf
    t, best = _nearest(near)
    # Shade by the face the hit point lies on, found from its position in the box frame.
    hit_t = np.where(np.isfinite(t), t, 0.0)
    c, s = cos_b[best, 0], sin_b[best, 0]
    rx, ry = hit_t * dx - ox[best, 0], hit_t * dy - oy[best, 0]
    local_x, local_y = rx * c + ry * s, -rx * s + ry * c
    z = np.float32(origin[2]) + hit_t * dz
    face = np.argmax(
        np.stack(
            [
                np.abs(local_x) / half_x[best, 0],
                np.abs(local_y) / half_y[best, 0],
                z / height[best, 0],
            ]
        ),
        axis=0,
    )
    sign_x, sign_y = np.sign(local_x), np.sign(local_y)
    shade = np.choose(
        face,
        [
            _side_shade(sign_x * c, sign_x * s, lamp),
            _side_shade(-sign_y * s, sign_y * c, lamp),
            np.ones(n),
        ],
    )
    colour = rgb[best].astype(np.float32) * shade[:, None]
    return t, colour


def _hit_cylinders(
    origin: np.ndarray,
    rays: np.ndarray,
    lamp: tuple[float, float],
    cylinders: np.ndarray,
    rgb: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest entry into a vertical cylinder (side or top disc) per ray, and its colour.

    Like `_hit_boxes`, the cylinders x pixels work reuses a few buffers, named by what they hold.
    """
    n = rays.shape[1]
    if len(cylinders) == 0:
        return np.full(n, np.inf, dtype=np.float32), np.zeros((n, 3), dtype=np.float32)
    cx, cy, radius, height = cylinders.astype(np.float32).T[:, :, None]
    px, py = np.float32(origin[0]) - cx, np.float32(origin[1]) - cy
    oz = np.float32(origin[2])
    dx, dy, dz = rays
    shape = (len(cylinders), n)
    half_b, t_side, scratch, t_top = (np.empty(shape, dtype=np.float32) for _ in range(4))
    # Side: |p + t d_xy| = r, entering root only, so the origin must be outside the circle.
    a = dx * dx + dy * dy
    c = px * px + py * py - radius * radius
    np.multiply(px, dx, out=half_b)
    np.multiply(py, dy, out=scratch)
    half_b += scratch
    np.multiply(half_b, half_b, out=t_side)
    np.multiply(c, a, out=scratch)
    t_side -= scratch
    side_ok = t_side >= 0.0
    np.sqrt(np.maximum(t_side, 0.0, out=t_side), out=t_side)
    t_side += half_b
    t_side /= -np.maximum(a, _TINY)
    np.multiply(t_side, dz, out=scratch)
    scratch += oz
    side_ok &= (scratch >= 0.0) & (scratch <= height) & (t_side > _EPS_T) & (c > 0.0)
    t_side[~side_ok] = np.inf
    # Top disc: only reachable from above, and not from inside the footprint (the camera's own
    # body); half_b is reused for the hit point's y offset.
    np.multiply(height - oz, _invert(dz.copy()), out=t_top)
    np.multiply(t_top, dx, out=scratch)
    scratch += px
    scratch *= scratch
    np.multiply(t_top, dy, out=half_b)
    half_b += py
    half_b *= half_b
    scratch += half_b
    top_ok = (scratch <= radius * radius) & (t_top > _EPS_T) & (oz > height) & (c > 0.0)
    t_top[~top_ok] = np.inf
    t, best = _nearest(np.minimum(t_side, t_top, out=scratch))
    pixels = np.arange(n)
    on_top = t_top[best, pixels] <= t_side[best, pixels]
    hit_t = np.where(np.isfinite(t), t, 0.0)
    r = radius[best, 0]
    side = _side_shade((px[best, 0] + hit_t * dx) / r, (py[best, 0] + hit_t * dy) / r, lamp)
    colour = rgb[best].astype(np.float32) * np.where(on_top, 1.0, side)[:, None]
    return t, colour


def with_border_boxes(scene: Scene) -> Scene:
    """`scene` with its arena border as four boxes (as thick as the physics walls, reaching past
    the corners), the way the reference renderer needs it; unchanged if it has no arena."""
    if scene.arena is None:
        return scene
    w, h, wh = scene.arena
    t = WALL_RADIUS
    border = [
        (w / 2, -t / 2, 0.0, w / 2 + t, t / 2, wh),
        (w / 2, h + t / 2, 0.0, w / 2 + t, t / 2, wh),
        (-t / 2, h / 2, 0.0, t / 2, h / 2 + t, wh),
        (w + t / 2, h / 2, 0.0, t / 2, h / 2 + t, wh),
    ]
    return dataclasses.replace(
        scene,
        boxes=np.concatenate([scene.boxes, np.array(border, dtype=float)]),
        box_rgb=np.concatenate([scene.box_rgb, np.array([scene.arena_rgb] * 4, dtype=np.uint8)]),
        arena=None,
    )
