"""The live viewer's link to a running swarm: subscriptions, camera frames, keys and admin.

It subscribes only to observer keys (`observe/*`, the clock, robots' `lcd` and `status`,
liveliness tokens) and queries `observe/camera/<id>`; the only things it puts are key
presses on `robot/<id>/key` (as `swarm-ctl key` does) and admin queries with the operator's
token.  Zenoh callbacks only hand samples to the loop (world.net.to_loop).
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import logging
from typing import Any

import cv2
import numpy as np
import zenoh

from viewer import parse
from viewer.state import LiveState
from world.errors import PayloadError
from world.net import query, to_loop
from world.protocol import Keys, dumps, loads, robot_id_from_key

log = logging.getLogger("swarm.view")
CAMERA_PERIOD_S = 0.5
"""Each robot's camera is fetched at most twice a wall second (the world allows 30/s in all)."""
CAMERA_FETCHES_PER_S = 20.0
ADMIN_TIMEOUT_S = 5.0


class AdminError(Exception):
    """The world refused or did not answer an admin operation."""


class LiveFeed:
    """Feeds a `LiveState` from one world and acts on it for the page."""

    def __init__(
        self, session: zenoh.Session, keys: Keys, state: LiveState, *, admin: bool = True
    ) -> None:
        self.session, self.keys, self.state = session, keys, state
        self.controls = admin
        """Whether the page offers world controls (the router decides what gets through)."""
        self.viewers = 0
        """Pages connected now; camera frames are fetched only while someone watches."""
        self._declared: list[Any] = []

    def declare(self) -> None:
        loop = asyncio.get_running_loop()
        s, k, st = self.session, self.keys, self.state
        live = s.liveliness()
        self._declared = [
            s.declare_subscriber(k.truth, to_loop(loop, lambda x: st.on_truth(_bytes(x)))),
            s.declare_subscriber(k.metrics, to_loop(loop, lambda x: st.on_metrics(_bytes(x)))),
            s.declare_subscriber(k.events, to_loop(loop, lambda x: st.on_event(_bytes(x)))),
            s.declare_subscriber(k.clock, to_loop(loop, lambda x: st.on_clock(_bytes(x)))),
            s.declare_subscriber(
                f"{k.root}/robot/*/lcd",
                to_loop(loop, lambda x: st.on_robot("lcd", str(x.key_expr), _bytes(x))),
            ),
            s.declare_subscriber(
                f"{k.root}/robot/*/status",
                to_loop(loop, lambda x: st.on_robot("status", str(x.key_expr), _bytes(x))),
            ),
            live.declare_subscriber(k.world_alive, to_loop(loop, self._on_world), history=True),
            live.declare_subscriber(
                f"{k.root}/alive/*", to_loop(loop, self._on_robot_token), history=True
            ),
        ]

    def close(self) -> None:
        for entity in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        self._declared.clear()

    def _on_world(self, sample: zenoh.Sample) -> None:
        self.state.on_world_token(sample.kind == zenoh.SampleKind.PUT)

    def _on_robot_token(self, sample: zenoh.Sample) -> None:
        try:
            rid = robot_id_from_key(str(sample.key_expr), "alive")
        except PayloadError:
            self.state.rejected["liveliness"] += 1
            return
        self.state.on_robot_token(rid, sample.kind == zenoh.SampleKind.PUT)

    # actions ---------------------------------------------------------------------------------
    def press(self, robot_id: int, key: int) -> None:
        """Press an EyeBot key of one robot, exactly as `swarm-ctl key K --id N` does."""
        if not self.controls:
            raise AdminError("this viewer is read-only (--read-only)")
        self.session.put(self.keys.key(robot_id), dumps({"key": key}))

    async def admin(self, op: str, **fields: Any) -> dict[str, Any]:
        if op != "status" and not self.controls:
            raise AdminError("this viewer is read-only (--read-only)")
        payload = dumps(fields)
        replies = await query(self.session, self.keys.admin(op), payload, ADMIN_TIMEOUT_S)
        if not replies:
            raise AdminError("the world does not answer")
        reply = replies[0]
        if reply.ok is None:
            raise AdminError(_error_text(reply.err.payload.to_bytes() if reply.err else b""))
        try:
            data: dict[str, Any] = loads(reply.ok.payload.to_bytes(), 1 << 20)
        except PayloadError as exc:
            raise AdminError(f"bad reply from the world: {exc}") from exc
        return data

    # camera ----------------------------------------------------------------------------------
    async def run_cameras(self) -> None:
        """Task: fetch the frames the robots' cameras took, while a page is open."""
        while True:
            ids = self._camera_ids()
            if not self.viewers or not ids or not self.state.world_up:
                await asyncio.sleep(CAMERA_PERIOD_S)
                continue
            for rid in ids:
                await self._fetch_camera(rid)
            await asyncio.sleep(max(CAMERA_PERIOD_S, len(ids) / CAMERA_FETCHES_PER_S))

    def _camera_ids(self) -> list[int]:
        truth = self.state.truth or {}
        return [r["id"] for r in truth.get("robots", []) if r["status"] == "alive"]

    async def _fetch_camera(self, rid: int) -> None:
        seen = self.state.robots.get(rid)
        frame_t = seen.status.get("frame_t") if seen and seen.status else None
        ask = dumps({"t": frame_t} if frame_t is not None else {})
        try:
            replies = await query(self.session, self.keys.camera_view(rid), ask, timeout=1.0)
        except zenoh.ZError:
            return
        if not replies or replies[0].ok is None:
            return  # no frame yet, or the world is busy
        reply = replies[0].ok
        raw = reply.payload.to_bytes()
        try:
            if reply.attachment is None:
                raise PayloadError("camera reply without attachment")
            meta = parse.camera_meta(reply.attachment.to_bytes(), len(raw))
        except PayloadError:
            self.state.rejected["camera"] += 1
            return
        known = self.state.robots.get(rid)
        cached = known.camera if known else None
        if cached is not None and cached["t"] == meta["t"]:
            return
        image = np.frombuffer(raw, np.uint8).reshape(meta["shape"])
        ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        if not ok:
            return
        # SIR's detections belong to this frame only if it is the one SIR reported on.
        status = known.status if known else None
        detections = status["detections"] if status and status["frame_t"] == meta["t"] else None
        self.state.on_camera(
            rid,
            {
                "t": meta["t"],
                "shape": meta["shape"],
                "png": base64.b64encode(png.tobytes()).decode(),
                "detections": detections,
            },
        )


def _bytes(sample: zenoh.Sample) -> bytes:
    return bytes(sample.payload.to_bytes())


def _error_text(raw: bytes) -> str:
    try:
        body = json.loads(raw[:4096])
        return f"{body.get('error')}: {body.get('message')}"
    except (ValueError, AttributeError):
        return raw[:200].decode(errors="replace") or "refused"
