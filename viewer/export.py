"""`swarm-replay`: summarise a recording, or export it as an MP4 video of the arena (cv2).

Frame i shows the latest truth at simulated time t0 + i × speed / fps, drawn as the world's
snapshots are (world.snapshot), plus each robot's believed cluster point (viewer.frames)
and the clustering figures.  So a video has floor((t1 − t0) × fps / speed) + 1 frames, and
its size is the snapshot's rounded up to even numbers, as video codecs want.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from viewer.errors import RecordingError
from viewer.frames import own_to_arena
from viewer.recording import Recording, latest
from world.argtypes import positive
from world.model import hue_rgb
from world.snapshot import MARGIN_PX, render_topdown


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-replay",
        description="Summarise a recording (swarm-world --record), or export it as MP4.",
    )
    p.add_argument("recording", metavar="FILE.mcap")
    p.add_argument("--mp4", metavar="OUT.mp4", help="write a video of the arena here")
    p.add_argument("--fps", type=positive, default=10.0, help="video frames a second (default 10)")
    p.add_argument(
        "--speed",
        type=positive,
        default=1.0,
        help="simulated seconds per video second (default 1)",
    )
    p.add_argument("--px-per-m", type=int, default=250, help="pixels per arena metre (default 250)")
    p.add_argument("--start", type=float, help="first simulated second (default: the start)")
    p.add_argument("--end", type=float, help="last simulated second (default: the end)")
    return p


def frame_times(t0: float, t1: float, fps: float, speed: float) -> list[float]:
    n = math.floor((t1 - t0) * fps / speed + 1e-9) + 1
    return [t0 + i * speed / fps for i in range(max(n, 1))]


def render_frame(rec: Recording, t: float, px_per_m: int) -> np.ndarray:
    """The arena at simulated time `t` as a BGR image, with cluster points and figures."""
    truth = rec.truth_at(t)
    img = render_topdown(truth, px_per_m)
    h = truth["arena"]["height"]

    def px(x: float, y: float) -> tuple[int, int]:
        return int(MARGIN_PX + x * px_per_m), int(MARGIN_PX + (h - y) * px_per_m)

    for robot in truth["robots"]:
        status = latest(rec.statuses.get(robot["id"], []), t) or {}
        point = status.get("cluster_point")
        if point is None or robot["status"] != "alive":
            continue
        cx, cy = own_to_arena(robot["pose"], robot["odometry"], point)
        r, g, b = hue_rgb(robot["hue"], 0.8, 1.0)
        centre = px(cx, cy)
        cv2.drawMarker(img, centre, (b, g, r), cv2.MARKER_TILTED_CROSS, 14, 2)
        cv2.line(img, px(*robot["pose"][:2]), centre, (b, g, r), 1, cv2.LINE_AA)
    m = latest(rec.metrics, t)
    if m is not None:
        text = f"largest {m['largest']}/{m['cubes']}  clusters {m['clusters']}"
        cv2.putText(
            img,
            text,
            (MARGIN_PX + 120, MARGIN_PX - 5),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return img


def export_mp4(
    rec: Recording,
    out: str | Path,
    fps: float = 10.0,
    speed: float = 1.0,
    px_per_m: int = 250,
    start: float | None = None,
    end: float | None = None,
) -> dict[str, Any]:
    """Write the video; returns its frame count and size."""
    t0 = rec.t0 if start is None else max(rec.t0, start)
    t1 = rec.t1 if end is None else min(rec.t1, end)
    if t1 < t0:
        raise RecordingError(f"nothing to export between {t0} and {t1} s")
    times = frame_times(t0, t1, fps, speed)
    first = render_frame(rec, times[0], px_per_m)
    height, width = first.shape[0] + first.shape[0] % 2, first.shape[1] + first.shape[1] % 2
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter.fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        raise RecordingError(f"cv2 cannot write an MP4 video to {out}")
    try:
        for i, t in enumerate(times):
            img = first if i == 0 else render_frame(rec, t, px_per_m)
            canvas = np.zeros((height, width, 3), np.uint8)
            canvas[: img.shape[0], : img.shape[1]] = img
            writer.write(canvas)
    finally:
        writer.release()
    return {
        "mp4": str(out),
        "frames": len(times),
        "width": width,
        "height": height,
        "fps": fps,
        "t0": t0,
        "t1": t1,
    }


def summary(rec: Recording) -> dict[str, Any]:
    final = rec.final_truth
    m = rec.metrics[-1][1] if rec.metrics else {}
    return {
        "world": rec.meta.get("world"),
        "t0": rec.t0,
        "t1": rec.t1,
        "truth_messages": len(rec.truths),
        "metrics_messages": len(rec.metrics),
        "events": len(rec.events),
        "robots": rec.robot_ids() or [r["id"] for r in final["robots"]],
        "lcd_messages": sum(len(v) for v in rec.lcds.values()),
        "status_messages": sum(len(v) for v in rec.statuses.values()),
        "rejected": rec.rejected,
        "final": {
            "clusters": m.get("clusters"),
            "largest": m.get("largest"),
            "cubes": len(final["cubes"]),
            "single_cluster": m.get("single_cluster"),
        },
    }


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.px_per_m < 20 or args.px_per_m > 2000:
        print("swarm-replay: --px-per-m must be in 20..2000", file=sys.stderr)
        return 2
    try:
        rec = Recording.load(args.recording)
        if args.mp4:
            result = export_mp4(
                rec, args.mp4, args.fps, args.speed, args.px_per_m, args.start, args.end
            )
        else:
            result = summary(rec)
    except RecordingError as exc:
        print(f"swarm-replay: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
