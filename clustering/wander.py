"""The `wander` strategy: a wall-avoiding wanderer that exercises every device.

It is the robot runtime's test controller, not a clustering strategy: a sensing task
reads the PSDs and camera (with the ImageFilter's hue mask), a Commander runs a
Wanderer behaviour that drives straight and turns away from obstacles, and the radio
says hello to the others now and then.
"""

from __future__ import annotations

import math
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clustering.behavior import Behavior, Result, Status
from clustering.commander import Commander
from robotics.errors import WorldUnavailable
from robotics.psds import PsdReading
from robotics.runtime import Devices, until_world

CRUISE_MPS = 0.15
OBSTACLE_M = 0.15
POLL_S = 0.1
CAMERA_EVERY_S = 1.0
HELLO_EVERY_S = 5.0
CUBE_HUE, HUE_TOLERANCE = 0, 8


@dataclass
class Senses:
    """The latest readings, written by the sensing task, read by the Wanderer."""

    psd: PsdReading | None = None
    cube_pixels: int = 0
    heard: dict[int, float] = field(default_factory=dict)


class Wanderer(Behavior):
    name = "Wanderer"

    def __init__(self, devices: Devices, senses: Senses, rng: np.random.Generator) -> None:
        self.d, self.senses, self.rng = devices, senses, rng

    async def run(self) -> Result:
        d = self.d
        await d.drive.set_speed(CRUISE_MPS, 0.0)
        while True:
            await d.timer.sleep(POLL_S)
            psd = await d.psds.read()
            self.senses.psd = psd
            if await d.drive.stalled():
                await d.drive.straight(-0.08, 0.1)
                await d.drive.wait(5.0)
                return Result.STALLED
            if psd.nearest < OBSTACLE_M:
                side = 1.0 if psd.right < psd.left else -1.0
                await d.drive.turn(side * float(self.rng.uniform(60, 150)), 120.0)
                await d.drive.wait(5.0)
                return Result.OBSTACLE


async def sense(devices: Devices, senses: Senses, status: Status) -> None:
    """Task: camera and radio, the SIR of this test controller."""
    d = devices
    next_hello = 0.0
    while True:
        try:
            await until_world(d)
            frame = await d.camera.frame()
            hues = d.image_filter.hue(frame.image)
            senses.cube_pixels = int(d.image_filter.hue_mask(hues, CUBE_HUE, HUE_TOLERANCE).sum())
            status.density = senses.cube_pixels / hues.size
            if d.timer.now() >= next_hello:
                x, y, th = await d.drive.position()
                d.radio.broadcast({"hello": d.robot_id, "pose": [x, y, math.radians(th)]})
                next_hello = d.timer.now() + HELLO_EVERY_S
            while (msg := await d.radio.receive(timeout=0.0)) is not None:
                senses.heard[msg.sender] = msg.t_sent
            status.note = f"heard {len(senses.heard)} robots"
        except WorldUnavailable:
            continue
        d.camera.want(d.timer.now() + CAMERA_EVERY_S)
        await d.timer.sleep(CAMERA_EVERY_S)


def wander_tasks(devices: Devices, status: Status, seed: int) -> list[Coroutine[Any, Any, None]]:
    senses = Senses()
    rng = np.random.default_rng([seed, devices.robot_id])
    wanderer = Wanderer(devices, senses, rng)
    commander = Commander(devices, status, {"wander": wanderer}, "wander", lambda _b, _r: "wander")
    return [sense(devices, senses, status), commander.run()]
