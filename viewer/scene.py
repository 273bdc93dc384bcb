"""Ground truth as a Foxglove `foxglove.SceneUpdate`, so a recording opens in Foxglove's 3D panel.

One entity per message (id "arena", frame "arena", z up, metres): the floor, the walls and
cubes as boxes, each robot as a cylinder with a heading arrow and its id as text, and each
believed cluster point (from the robots' telemetry, mapped into the arena by
viewer.frames) as a sphere in the robot's colour.  Only the primitive fields used here are
in the schema; Foxglove recognises the message by its schema name.
"""

from __future__ import annotations

import math
from typing import Any

from viewer.frames import own_to_arena
from world.model import CUBE_RGB, FLOOR_RGB, WALL_RGB, hue_rgb

SCHEMA_NAME = "foxglove.SceneUpdate"
FRAME_ID = "arena"
ROBOT_HEIGHT_M = 0.08
WALL_HEIGHT_M = 0.15


def _colour(rgb: tuple[int, int, int], alpha: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0] / 255, "g": rgb[1] / 255, "b": rgb[2] / 255, "a": alpha}


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> dict[str, Any]:
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
    }


def _box(
    x: float, y: float, z: float, yaw: float, size: tuple[float, float, float], rgb: Any
) -> dict[str, Any]:
    return {"pose": _pose(x, y, z, yaw), "size": dict(zip("xyz", size, strict=True)), "color": rgb}


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def scene_update(truth: dict[str, Any], statuses: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """A SceneUpdate of one truth message (`viewer.parse.truth` shape) and robot statuses."""
    arena = truth["arena"]
    w, h = arena["width"], arena["height"]
    cubes = [_box(w / 2, h / 2, -0.005, 0.0, (w, h, 0.01), _colour(FLOOR_RGB))]
    wall = _colour(WALL_RGB)
    thick = 0.02
    for x1, y1, x2, y2 in ((0, 0, w, 0), (w, 0, w, h), (w, h, 0, h), (0, h, 0, 0)):
        cubes.append(_wall(x1, y1, x2, y2, thick, wall))
    for seg in arena["walls"]:
        cubes.append(_wall(seg["x1"], seg["y1"], seg["x2"], seg["y2"], seg["thickness"], wall))
    size = truth["cube_size"]
    red = _colour(CUBE_RGB)
    cubes += [_box(x, y, size / 2, th, (size, size, size), red) for x, y, th in truth["cubes"]]
    cylinders, arrows, texts, spheres = [], [], [], []
    for robot in truth["robots"]:
        x, y, th = robot["pose"]
        r = robot["radius"]
        alive = robot["status"] == "alive"
        paint = _colour(hue_rgb(robot["hue"]) if alive else (90, 90, 90))
        cylinders.append(
            {
                "pose": _pose(x, y, ROBOT_HEIGHT_M / 2, th),
                "size": {"x": 2 * r, "y": 2 * r, "z": ROBOT_HEIGHT_M},
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": paint,
            }
        )
        arrows.append(
            {
                "pose": _pose(x, y, ROBOT_HEIGHT_M + 0.01, th),
                "shaft_length": r,
                "shaft_diameter": 0.01,
                "head_length": 0.03,
                "head_diameter": 0.03,
                "color": _colour((20, 20, 20)),
            }
        )
        texts.append(
            {
                "pose": _pose(x, y, ROBOT_HEIGHT_M + 0.06),
                "billboard": True,
                "font_size": 14.0,
                "scale_invariant": True,
                "color": _colour((255, 255, 255)),
                "text": str(robot["id"]) + ("" if alive else " (dead)"),
            }
        )
        point = (statuses.get(robot["id"]) or {}).get("cluster_point")
        if point is not None and alive:
            cx, cy = own_to_arena(robot["pose"], robot["odometry"], point)
            spheres.append(
                {
                    "pose": _pose(cx, cy, 0.02),
                    "size": {"x": 0.04, "y": 0.04, "z": 0.04},
                    "color": _colour(hue_rgb(robot["hue"]), 0.8),
                }
            )
    entity = {
        "timestamp": _stamp(truth["t"]),
        "frame_id": FRAME_ID,
        "id": "arena",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        "arrows": arrows,
        "cubes": cubes,
        "spheres": spheres,
        "cylinders": cylinders,
        "lines": [],
        "triangles": [],
        "texts": texts,
        "models": [],
    }
    return {"deletions": [], "entities": [entity]}


def _wall(x1: float, y1: float, x2: float, y2: float, thick: float, rgb: Any) -> dict[str, Any]:
    length = math.hypot(x2 - x1, y2 - y1) + thick
    yaw = math.atan2(y2 - y1, x2 - x1)
    mid = ((x1 + x2) / 2, (y1 + y2) / 2)
    return _box(mid[0], mid[1], WALL_HEIGHT_M / 2, yaw, (length, thick, WALL_HEIGHT_M), rgb)


_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_COLOUR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}


def _primitive(**extra: Any) -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "object", "properties": {"pose": _POSE, "color": _COLOUR, **extra}},
    }


SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_NAME,
    "description": "An update to the entities of a 3D scene (subset of Foxglove's schema)",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lifetime": _TIME,
                    "frame_locked": {"type": "boolean"},
                    "metadata": {"type": "array", "items": {"type": "object"}},
                    "arrows": _primitive(
                        shaft_length={"type": "number"},
                        shaft_diameter={"type": "number"},
                        head_length={"type": "number"},
                        head_diameter={"type": "number"},
                    ),
                    "cubes": _primitive(size=_VEC3),
                    "spheres": _primitive(size=_VEC3),
                    "cylinders": _primitive(
                        size=_VEC3,
                        bottom_scale={"type": "number"},
                        top_scale={"type": "number"},
                    ),
                    "lines": {"type": "array", "items": {"type": "object"}},
                    "triangles": {"type": "array", "items": {"type": "object"}},
                    "texts": _primitive(
                        billboard={"type": "boolean"},
                        font_size={"type": "number"},
                        scale_invariant={"type": "boolean"},
                        text={"type": "string"},
                    ),
                    "models": {"type": "array", "items": {"type": "object"}},
                },
            },
        },
    },
}
