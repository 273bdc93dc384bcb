"""Top-down PNG of the ground truth (cv2): walls, cubes, robots with id and heading."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from world.model import CUBE_RGB, FLOOR_RGB, hue_rgb

PX_PER_M = 300
MARGIN_PX = 20


def render_topdown(truth: dict[str, Any], px_per_m: int = PX_PER_M) -> np.ndarray:
    """A BGR image of the arena from a ground-truth message (the `observe/truth` schema)."""
    arena = truth["arena"]
    w, h = arena["width"], arena["height"]
    img = np.full(
        (int(h * px_per_m) + 2 * MARGIN_PX, int(w * px_per_m) + 2 * MARGIN_PX, 3), 60, np.uint8
    )

    def px(x: float, y: float) -> tuple[int, int]:
        return int(MARGIN_PX + x * px_per_m), int(MARGIN_PX + (h - y) * px_per_m)

    cv2.rectangle(img, px(0, h), px(w, 0), _bgr(FLOOR_RGB), -1)
    cv2.rectangle(img, px(0, h), px(w, 0), (235, 235, 235), 3)
    for wall in arena.get("walls", []):
        cv2.line(
            img,
            px(wall["x1"], wall["y1"]),
            px(wall["x2"], wall["y2"]),
            (235, 235, 235),
            max(2, int(wall.get("thickness", 0.02) * px_per_m)),
        )
    size = truth["cube_size"]
    for x, y, theta in truth["cubes"]:
        half = size / 2
        corners = [
            (
                x + half * (math.cos(theta) * cx - math.sin(theta) * cy),
                y + half * (math.sin(theta) * cx + math.cos(theta) * cy),
            )
            for cx, cy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
        cv2.fillPoly(img, [np.array([px(*c) for c in corners], np.int32)], _bgr(CUBE_RGB))
    for robot in truth["robots"]:
        x, y, theta = robot["pose"]
        r = robot.get("radius", 0.06)
        alive = robot.get("status") == "alive"
        color = _bgr(hue_rgb(robot.get("hue", 210.0))) if alive else (90, 90, 90)
        cv2.circle(img, px(x, y), int(r * px_per_m), color, -1)
        cv2.circle(img, px(x, y), int(r * px_per_m), (20, 20, 20), 1)
        tip = px(x + r * math.cos(theta), y + r * math.sin(theta))
        cv2.line(img, px(x, y), tip, (20, 20, 20), 2)
        if not alive:
            a, b = px(x - r * 0.6, y - r * 0.6), px(x + r * 0.6, y + r * 0.6)
            cv2.line(img, a, b, (0, 0, 0), 2)
            cv2.line(img, (a[0], b[1]), (b[0], a[1]), (0, 0, 0), 2)
        cv2.putText(
            img,
            str(robot["id"]),
            px(x + r, y + r),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    label = f"t={truth['t']:.1f}s"
    cv2.putText(
        img,
        label,
        (MARGIN_PX, MARGIN_PX - 5),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.45,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return img


def write_png(truth: dict[str, Any], path: str | Path) -> Path:
    """Write the top-down PNG atomically: a watcher that rewrites `latest.png` every few
    seconds must never let a reader see half a file (the compose test read an empty one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_bytes(encode_png(truth))
    os.replace(partial, path)
    return path


def encode_png(truth: dict[str, Any]) -> bytes:
    """The top-down PNG's bytes (for `world.outdir.OutDir.write`)."""
    ok, png = cv2.imencode(".png", render_topdown(truth))
    if not ok:
        raise OSError("cannot encode the snapshot")
    return bytes(png.tobytes())


def _bgr(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    return rgb[2], rgb[1], rgb[0]
