"""The simulation core, free of any networking: bodies, drive controllers, sensors, time.

`swarm-world` wraps one `Simulation` in Zenoh (world/server.py); tests and the
calibration routine drive it directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from world import camera, psd
from world.drive import VWController
from world.errors import UnknownRobotError
from world.metrics import ClusterStats, clusters, link_distance_for
from world.model import (
    CUBE_RGB,
    WALL_RGB,
    NoiseModel,
    Pose,
    RobotModel,
    Scenario,
    hue_rgb,
    robot_hue,
)
from world.physics import Arena
from world.scenario import free_pose

DT = 0.01
"""Fixed physics step (s); lockstep time advances in whole steps."""
ROBOT_HEIGHT_M = 0.08
"""Height of a robot body as cameras see it."""
ENCODER_STREAM = 0xE7C0
"""Seeds each robot's wheel-encoder noise, apart from the stream of its other sensors."""
ALIVE, INERT = "alive", "inert"


@dataclass
class RobotRecord:
    """What the world knows of one robot process and its body."""

    robot_id: int
    hue: float
    controller: VWController
    rng: np.random.Generator
    status: str = ALIVE
    deaths: int = 0


@dataclass
class Simulation:
    """Arena plus per-robot drive state, advanced in fixed steps of `dt`."""

    scenario: Scenario
    model: RobotModel = field(default_factory=RobotModel)
    dt: float = DT
    t: float = 0.0
    link_factor: float = 1.5

    def __post_init__(self) -> None:
        self.arena = Arena(self.scenario)
        self.robots: dict[int, RobotRecord] = {}
        self._scene: tuple[tuple[float, int], camera.Scene] | None = None
        """The scene of `scene()` and the (time, arena version) it shows."""

    @property
    def noise(self) -> NoiseModel:
        return self.scenario.noise

    # lifecycle -----------------------------------------------------------------------------
    def spawn(self, robot_id: int, pose: Pose | None = None) -> RobotRecord:
        """Create (or bring back to life) the body of `robot_id`."""
        existing = self.robots.get(robot_id)
        if existing is not None:
            existing.status = ALIVE
            self.arena.revive(robot_id)
            return existing
        if pose is None:
            pose = self.scenario.robot_starts.get(robot_id)
            if pose is not None and self.overlap(pose) is not None:
                pose = None  # a start the swarm has moved onto since: a free pose instead
        if pose is None:
            # Seeded by the id, not drawn from one shared stream: a robot's start pose does
            # not depend on the order in which the robots happened to register.
            place = np.random.default_rng(
                np.random.SeedSequence([self.scenario.seed, robot_id, 0x5AA7])
            )
            pose = free_pose(
                self.scenario.width,
                self.scenario.height,
                self._occupied(),
                self.model,
                place,
                fits=lambda p: self.overlap(p) is None,
            )
        self.arena.add_robot(robot_id, pose, self.model)
        rng = np.random.default_rng(np.random.SeedSequence([self.scenario.seed, robot_id]))
        encoder = np.random.default_rng(
            np.random.SeedSequence([self.scenario.seed, robot_id, ENCODER_STREAM])
        )
        record = RobotRecord(
            robot_id,
            robot_hue(robot_id),
            VWController(self.model, self.noise, rng, encoder),
            rng,
        )
        self.robots[robot_id] = record
        return record

    def overlap(self, pose: Pose) -> str | None:
        """What a new robot body at `pose` would overlap (a robot, a cube, a wall), or None.

        `spawn` places a pose it is given as it is (a checkpoint's bodies may touch);
        the server refuses a requested pose that overlaps (docs/protocol.md, Register)."""
        return self.arena.overlap(pose, self.model.radius_m)

    def make_inert(self, robot_id: int) -> None:
        record = self.record(robot_id)
        if record.status == ALIVE:
            record.status = INERT
            record.deaths += 1
            record.controller.stop()
            record.controller.v_cmd = record.controller.w_cmd = 0.0
            self.arena.make_inert(robot_id)

    def remove(self, robot_id: int) -> None:
        self.record(robot_id)
        self.arena.remove_robot(robot_id)
        del self.robots[robot_id]

    def record(self, robot_id: int) -> RobotRecord:
        try:
            return self.robots[robot_id]
        except KeyError:
            raise UnknownRobotError(f"no robot body with id {robot_id}") from None

    def _occupied(self) -> list[tuple[float, float, float]]:
        cube_r = self.scenario.cube_size * math.sqrt(2) / 2
        out = [(p.x, p.y, cube_r) for p in self.arena.cube_poses()]
        out += [
            (p.x, p.y, self.model.radius_m) for p in (self.arena.robot_pose(i) for i in self.robots)
        ]
        return out

    # time ----------------------------------------------------------------------------------
    def step(self) -> None:
        """One physics step: controllers command, pymunk integrates, encoders measure.

        The bodies' motion is read in one batch after the step (`Arena.motion`)."""
        dt = self.dt
        alive = []
        for rid, rec in self.robots.items():
            if rec.status == ALIVE:
                alive.append(rid)
                self.arena.drive(rid, *rec.controller.command(dt))
            else:
                self.arena.drive(rid, 0.0, 0.0)
        self.arena.step(dt)
        if alive:
            forward, turning = self.arena.motion(alive)
            for rid, v, w in zip(alive, forward.tolist(), turning.tolist(), strict=True):
                self.robots[rid].controller.measure(v, w, dt)
        self.t = round(self.t + dt, 9)

    # sensors -------------------------------------------------------------------------------
    def psd(self, robot_id: int) -> list[float]:
        rec = self.record(robot_id)
        p = self.arena.robot_pose(robot_id)
        true = psd.true_distances(
            self.arena.space, p.x, p.y, p.theta, self.model.radius_m, self.model.psd
        )
        return [psd.reading(d, self.model.psd, self.noise, rec.rng) for d in true]

    def camera_frame(self, robot_id: int) -> np.ndarray:
        rec = self.record(robot_id)
        p = self.arena.robot_pose(robot_id)
        return camera.render(
            self.model.camera,
            p.x,
            p.y,
            p.theta,
            self.scene(),
            self.noise.camera_sigma,
            rec.rng,
        )

    def odometry(self, robot_id: int) -> tuple[float, float, float]:
        o = self.record(robot_id).controller.odometry
        return o.x, o.y, o.theta

    def set_odometry(self, robot_id: int, x: float, y: float, theta: float) -> None:
        """Re-base the robot's own frame (thesis 6.1.1: a new cluster point is a new origin)."""
        o = self.record(robot_id).controller.odometry
        o.x, o.y, o.theta = x, y, math.atan2(math.sin(theta), math.cos(theta))

    def compass(self, robot_id: int) -> float:
        return self.record(robot_id).controller.compass(self.arena.robot_pose(robot_id).theta)

    def scene(self) -> camera.Scene:
        """What cameras see: cubes, inner walls, the arena border and every robot body (a
        camera never sees the body it is on, so one scene serves every robot).

        Built when first asked for in a physics step, and again only once something it
        shows has changed: the time, or the arena's bodies (`Arena.version`).  The geometry
        of unmoved cubes is taken over from the last scene (`Scene.with_boxes_of`)."""
        key = (self.t, self.arena.version)
        cached = self._scene
        if cached is not None and cached[0] == key:
            return cached[1]
        s = self.scenario
        size, wh = s.cube_size, s.wall_height
        cubes = self.arena.cube_array()
        boxes = np.empty((len(cubes) + len(s.walls), 6))
        boxes[: len(cubes), :3] = cubes
        boxes[: len(cubes), 3:] = (size / 2, size / 2, size)
        for i, w in enumerate(s.walls, start=len(cubes)):
            boxes[i] = (
                (w.x1 + w.x2) / 2,
                (w.y1 + w.y2) / 2,
                math.atan2(w.y2 - w.y1, w.x2 - w.x1),
                math.hypot(w.x2 - w.x1, w.y2 - w.y1) / 2 + w.thickness / 2,
                w.thickness / 2,
                wh,
            )
        rgb = np.array([CUBE_RGB] * len(cubes) + [WALL_RGB] * len(s.walls), np.uint8)
        cylinders, cylinder_rgb = [], []
        for rid, rec in self.robots.items():
            p = self.arena.robot_pose(rid)
            cylinders.append((p.x, p.y, self.model.radius_m, ROBOT_HEIGHT_M))
            alive = rec.status == ALIVE
            cylinder_rgb.append(hue_rgb(rec.hue) if alive else hue_rgb(rec.hue, 0.2, 0.4))
        arrays = (
            boxes,
            rgb.reshape(-1, 3),
            np.array(cylinders, float).reshape(-1, 4),
            np.array(cylinder_rgb, np.uint8).reshape(-1, 3),
        )
        for a in arrays:
            a.setflags(write=False)
        scene = camera.Scene(*arrays, arena=(s.width, s.height, wh))
        if cached is not None:
            scene = scene.with_boxes_of(cached[1])
        self._scene = (key, scene)
        return scene

    # observers -----------------------------------------------------------------------------
    def cluster_stats(self) -> ClusterStats:
        xy = np.array([[p.x, p.y] for p in self.arena.cube_poses()], float).reshape(-1, 2)
        return clusters(xy, link_distance_for(self.scenario.cube_size, self.link_factor))

    def truth(self) -> dict[str, Any]:
        """Ground truth for observers (schema `observe/truth` in docs/protocol.md)."""
        s = self.scenario
        robots = []
        for rid, rec in sorted(self.robots.items()):
            p = self.arena.robot_pose(rid)
            o = rec.controller.odometry
            robots.append(
                {
                    "id": rid,
                    "pose": [p.x, p.y, math.atan2(math.sin(p.theta), math.cos(p.theta))],
                    "status": rec.status,
                    "odometry": [o.x, o.y, o.theta],
                    "hue": rec.hue,
                    "radius": self.model.radius_m,
                    "stalled": rec.controller.stalled,
                }
            )
        return {
            "t": self.t,
            "arena": {"width": s.width, "height": s.height, "walls": [w.__dict__ for w in s.walls]},
            "cube_size": s.cube_size,
            "cubes": [p.as_list() for p in self.arena.cube_poses()],
            "robots": robots,
        }

    def reset_cubes(self, cubes: tuple[Pose, ...]) -> None:
        while self.arena.cubes:
            self.arena.remove_cube(0)
        for pose in cubes:
            self.arena.add_cube(pose)
        self.scenario = replace(self.scenario, cubes=cubes)
