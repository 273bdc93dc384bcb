"""SIR, Sensors and Image Recognition (thesis 4.8, 5.3, 6.2.1): the robot's picture of its surroundings.

The SIR task polls the PSDs and the drive state, grabs camera frames and runs the cube
detection of 6.2.1 on each, and keeps only the latest estimates for the behaviours.

The race of thesis 6.3.3 (the Pusher reading x of one estimate and y of the next) cannot
happen here: all tasks share one thread, a task is only ever switched at an `await`, and
SIR replaces an estimate by a new immutable object in one assignment, so a behaviour
always reads a consistent (x, y).  It would be harmless anyway, for the reason the thesis
gives: successive estimates converge on the cube.
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from clustering.bodies import robots_seen_in
from clustering.vision import DistanceTables, HueImage, detect_cube_in
from robotics.drive import DriveState
from robotics.errors import WorldUnavailable
from robotics.psds import PsdReading
from robotics.runtime import Devices, until_world
from robotics.telemetry import Detection

PSD_PERIOD_S = 0.1
CAMERA_PERIOD_S = 0.3
"""About three frames a simulated second; the EyeBot managed one or two (thesis 2.1)."""
FRESH_TIMEOUT_S = 0.5
STALL_LIMIT = 3
"""Consecutive stalled readings before the wheels count as stalled (thesis 6.4.2)."""
MEMORY_S = 20.0
"""Cubes sighted this recently are remembered, so the robot does not back into them."""
MEMORY_CUBES = 64
SAME_CUBE_M = 0.12
"""A sighting this near an older one is taken for the same cube, moved or seen again: the
cube a Pusher pushes is sighted every 0.3 s along its way, and the trail of its old
places must not read as cubes behind the robot."""
BACKING_CLEAR_M = 0.06 + 0.025 + 0.01
"""Robot radius and half a cube, plus 1 cm for a remembered cube placed a little off:
the centre distance at which backing up would touch it.  A cube beside the robot, farther
out than this, is left out; backing past it would at most nudge it sideways."""


@dataclass(frozen=True)
class CubeEstimate:
    """A sighted cube, in the robot's global frame (cluster point at the origin, 6.1.1)."""

    x: float
    y: float
    t: float
    distance: float
    """Distance from the robot centre when it was seen."""
    frame: int


@dataclass(frozen=True)
class Pose2:
    x: float
    y: float
    theta_deg: float

    def to_local(self, gx: float, gy: float) -> tuple[float, float]:
        """A global point in this pose's local frame (x forward, y left)."""
        th = math.radians(self.theta_deg)
        dx, dy = gx - self.x, gy - self.y
        return math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy

    def to_global(self, fx: float, ly: float) -> tuple[float, float]:
        th = math.radians(self.theta_deg)
        return self.x + math.cos(th) * fx - math.sin(th) * ly, self.y + math.sin(
            th
        ) * fx + math.cos(th) * ly

    def points_to_global(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(N, 2) local points (forward, left), such as wall feet seen, in the global frame."""
        local = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return np.array([self.to_global(f, left) for f, left in local]).reshape(-1, 2)

    def bearing_deg(self, gx: float, gy: float) -> float:
        fx, ly = self.to_local(gx, gy)
        return math.degrees(math.atan2(ly, fx))

    def distance(self, gx: float, gy: float) -> float:
        return math.hypot(gx - self.x, gy - self.y)


class SIR:
    def __init__(self, devices: Devices, tables: DistanceTables) -> None:
        self.d, self.tables = devices, tables
        self.psd: PsdReading | None = None
        self.drive: DriveState | None = None
        self.cube: CubeEstimate | None = None
        self.robots: npt.NDArray[np.float64] = np.empty((0, 2))
        """Centres of the robot bodies in the latest frame (`clustering.bodies`), in the
        robot's global frame; a Pusher looks there for robots in its way (thesis 5.3)."""
        self.seen: deque[CubeEstimate] = deque(maxlen=MEMORY_CUBES)
        """Recent sightings, one per cube, in the robot's global frame (cleared when the
        frame is re-based)."""
        self.frames = 0
        self.stall_count = 0
        self._updated = asyncio.Event()

    @property
    def pose(self) -> Pose2:
        d = self.drive
        return Pose2(d.x, d.y, d.theta_deg) if d else Pose2(0.0, 0.0, 0.0)

    @property
    def stalled(self) -> bool:
        return self.stall_count >= STALL_LIMIT

    async def poll(self) -> None:
        """One PSD and drive-state reading (behaviours call it too when they need it now)."""
        self.psd, self.drive = await self.d.psds.read_with_drive()
        self.stall_count = self.stall_count + 1 if self.drive.stalled else 0
        updated, self._updated = self._updated, asyncio.Event()
        updated.set()

    async def fresh(self) -> None:
        """Wait for SIR's next reading; read now if the SIR task has not delivered one in time."""
        try:
            await self.d.timer.wait_for(self._updated.wait(), FRESH_TIMEOUT_S, late_is_timeout=True)
        except TimeoutError:
            await self.poll()

    async def look(self) -> CubeEstimate | None:
        """Grab a frame and run the cube detection; the latest sighting (or None) is kept."""
        frame = await self.d.camera.frame()
        state = await self.d.drive.state()
        self.drive = state
        self.frames += 1
        pose = Pose2(state.x, state.y, state.theta_deg)
        image = HueImage.of(frame.image, self.tables, self.d.image_filter)
        self.robots = pose.points_to_global(robots_seen_in(image, self.tables))
        sighting = detect_cube_in(image, self.tables)
        found = [] if sighting is None else [Detection(sighting.row, sighting.start, sighting.end)]
        self.d.telemetry.set_detections(frame.t, found)
        if sighting is None:
            self.cube = None
            return None
        gx, gy = pose.to_global(sighting.forward, sighting.left)
        self.cube = CubeEstimate(
            gx, gy, frame.t, math.hypot(sighting.forward, sighting.left), self.frames
        )
        self._remember(self.cube)
        return self.cube

    def _remember(self, cube: CubeEstimate) -> None:
        kept = [c for c in self.seen if math.dist((c.x, c.y), (cube.x, cube.y)) >= SAME_CUBE_M]
        self.seen.clear()
        self.seen.extend(kept)
        self.seen.append(cube)

    def rebased(self) -> None:
        """The global frame moved (a new or corrected cluster point): sightings in the old
        one no longer say where cubes are."""
        self.cube = None
        self.robots = np.empty((0, 2))
        self.seen.clear()

    def room_behind(self, wanted: float) -> float:
        """How far, up to `wanted`, the robot can back up without touching a cube it saw in
        the last MEMORY_S seconds.

        No PSD looks back (thesis 2.1), so a robot backing up is blind, and recordings
        showed robots backing cubes into walls where no robot can get behind them again
        (`benchmarks/wall_cubes.py`).  Only cubes seen are known; one never seen is still
        hit, as the thesis robots would."""
        pose, now = self.pose, self.d.timer.now()
        room = wanted
        for cube in self.seen:
            if now - cube.t > MEMORY_S:
                continue
            ahead, left = pose.to_local(cube.x, cube.y)
            if ahead > 0.0 or abs(left) >= BACKING_CLEAR_M:
                continue
            room = min(room, max(0.0, -ahead - math.sqrt(BACKING_CLEAR_M**2 - left**2)))
        return room

    async def run(self) -> None:
        """Task: keep the estimates fresh (thesis 4.8: this process runs continuously)."""
        timer = self.d.timer
        next_frame = 0.0
        while True:
            try:
                await until_world(self.d)
                await self.poll()
                if timer.now() >= next_frame:
                    await self.look()
                    next_frame = timer.now() + CAMERA_PERIOD_S
                    self.d.camera.want(next_frame)
            except WorldUnavailable:
                continue
            await timer.sleep(PSD_PERIOD_S)
