"""The pymunk arena: walls, cubes and robot bodies, top-down with zero gravity.

Floor friction is modelled as in pymunk's ``examples/tank.py``: every moving body is
tied to a body that does not move (cubes) or to a kinematic control body (robots) by a
pivot joint and a gear joint with ``max_bias = 0``, so the joints only remove relative
velocity, with a force limit.  For a robot the limit is its drive force, so it can push
a cube but not a wall; for a cube it is Coulomb friction, mu * m * g.

Wheels grip far harder across the heading than along it: along it only the drive force
moves the robot, across it the tyres must slide on the floor.  The pivot joint's limit is
the same in every direction, so a groove joint along the heading adds the rest of the
tyres' friction across it (`RobotBody.grip`).  Without it one robot shoved another
sideways at 2 N, a motion the shoved robot's wheels never measured (docs/decisions.md,
"Wheels do not slide sideways").

The per-body work of a step runs inside pymunk (the joints above) or as whole arrays
(`Arena._contain` reads every body through `pymunk.batch`), and bodies at rest sleep:
pymunk skips a sleeping cube until something touches it (docs/decisions.md, "The cost
of a physics step").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymunk
import pymunk.batch

from world.model import Pose, RobotModel, Scenario

GRAVITY = 9.81
CUBE_FRICTION_MU = 0.5
ROBOT_FLOOR_MU = 0.8
WALL_RADIUS = 0.05
SUBSTEPS = 2
SLEEP_AFTER_S = 0.5
"""A body slower than IDLE_SPEED_MPS for this long sleeps until something touches it."""
IDLE_SPEED_MPS = 1e-3
GROOVE_HALF_M = 1e3
"""Half length of a robot's grip groove: far longer than any arena, so it never ends."""
OVERLAP_TOLERANCE_M = 1e-6
"""Bodies closer than this inside each other overlap (`Arena.overlap`); touching is fine."""
CAT_WALL, CAT_CUBE, CAT_ROBOT = 0b001, 0b010, 0b100
_BODY: Any = pymunk.Body  # typed as overloads, the properties' setters are not visible to mypy
_SET_POSITION = _BODY.position.fset
_SET_ANGLE = _BODY.angle.fset
_SET_VELOCITY = _BODY.velocity.fset
_SET_ANGULAR_VELOCITY = _BODY.angular_velocity.fset
_F = pymunk.batch.BodyFields
BATCH_FIELDS = _F.BODY_ID | _F.ANGLE | _F.POSITION | _F.VELOCITY | _F.ANGULAR_VELOCITY
"""Packed in this order (`pymunk.batch.get_body_layout`): angle, x, y, vx, vy, omega."""


@dataclass(frozen=True)
class _Order:
    """Body ids in the order pymunk lists them, each one's row and containment margin."""

    ids: np.ndarray
    row: dict[int, int]
    low: np.ndarray
    """(N, 1): how near x and y may come to 0; 0 for bodies kept in no table (control
    bodies), which never flags them."""
    high: np.ndarray
    """(N, 2): how near x and y may come to the width and height."""

    @staticmethod
    def of(
        ids: np.ndarray, margins: dict[int, tuple[pymunk.Body, float]], size: tuple[float, float]
    ) -> _Order:
        keys = [int(i) for i in ids]
        low = np.array([margins[k][1] if k in margins else 0.0 for k in keys]).reshape(-1, 1)
        return _Order(ids, {k: i for i, k in enumerate(keys)}, low, np.array(size) - low)


@dataclass
class RobotBody:
    """One robot in the space: the body that collides and the control body that drags it."""

    body: pymunk.Body
    control: pymunk.Body
    shape: pymunk.Circle
    pivot: pymunk.PivotJoint
    gear: pymunk.GearJoint
    grip: pymunk.GrooveJoint
    """Across the heading only: the tyres' friction beyond the pivot's limit, so a robot
    slides sideways only when pushed harder than mu * m * g."""
    model: RobotModel
    key: int = 0
    """The body's pymunk id, kept: reading `body.id` goes through cffi."""

    def drive(self, v: float, w: float, pose: tuple[float, float, float] | None = None) -> None:
        """Ask the wheels for forward speed v (m/s) and turn rate w (rad/s).

        The control body is put back on the robot's pose (x, y, heading; read from the body
        unless given) first: the grip's groove runs through it along the heading."""
        x, y, heading = pose or (*self.body.position, self.body.angle)
        # The property setters themselves: pymunk's attribute hook costs as much again.
        _SET_POSITION(self.control, (x, y))
        _SET_ANGLE(self.control, heading)
        _SET_VELOCITY(self.control, (v * math.cos(heading), v * math.sin(heading)))
        _SET_ANGULAR_VELOCITY(self.control, w)

    def set_traction(self, force: float) -> None:
        """Wheel force: the drive force when alive, floor friction when inert."""
        self.pivot.max_force = force
        self.gear.max_force = force * self.model.radius_m
        self.grip.max_force = max(0.0, ROBOT_FLOOR_MU * self.model.mass_kg * GRAVITY - force)

    @property
    def forward_speed(self) -> float:
        vx, vy = self.body.velocity
        return vx * math.cos(self.body.angle) + vy * math.sin(self.body.angle)


class Arena:
    """The physics of one world; the only owner of ground truth."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = 20
        self.space.sleep_time_threshold = SLEEP_AFTER_S
        self.space.idle_speed_threshold = IDLE_SPEED_MPS
        self.static = self.space.static_body
        self.cubes: list[pymunk.Body] = []
        self._cube_joints: dict[pymunk.Body, tuple[pymunk.Constraint, pymunk.Constraint]] = {}
        self.robots: dict[int, RobotBody] = {}
        self._margins: dict[int, tuple[pymunk.Body, float]] = {}
        """Per pymunk body id, the body and how far its centre must stay off the walls."""
        self._batch = pymunk.batch.Buffer()
        self._state = np.zeros((0, 6))
        """Per body, in pymunk's order, after the last step: angle, x, y, vx, vy, omega."""
        self._order: _Order | None = None
        """How the bodies of `_state` are ordered; rebuilt when a body comes, goes, sleeps
        or wakes."""
        self._cube_keys: list[int] = []
        """The pymunk ids of `cubes`, in their order."""
        self.version = 0
        """Counts changes to what is in the arena (bodies come and go, robots die and come
        back), for caches of what it shows."""
        self._build_walls()
        for pose in scenario.cubes:
            self.add_cube(pose)

    def _build_walls(self) -> None:
        w, h, r = self.scenario.width, self.scenario.height, WALL_RADIUS
        corners = [(-r, -r), (w + r, -r), (w + r, h + r), (-r, h + r)]
        segments = [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
        segments += [((s.x1, s.y1), (s.x2, s.y2)) for s in self.scenario.walls]
        radii = [r] * 4 + [s.thickness / 2 for s in self.scenario.walls]
        for (a, b), radius in zip(segments, radii, strict=True):
            seg = pymunk.Segment(self.static, a, b, radius)
            seg.friction = 0.6
            seg.elasticity = 0.0
            seg.filter = pymunk.ShapeFilter(categories=CAT_WALL)
            self.space.add(seg)

    def add_cube(self, pose: Pose) -> pymunk.Body:
        size, mass = self.scenario.cube_size, self.scenario.cube_mass
        body = pymunk.Body(mass, pymunk.moment_for_box(mass, (size, size)))
        body.position = (pose.x, pose.y)
        body.angle = pose.theta
        shape = pymunk.Poly.create_box(body, (size, size))
        shape.friction = 0.6
        shape.elasticity = 0.0
        shape.filter = pymunk.ShapeFilter(categories=CAT_CUBE)
        pivot = pymunk.PivotJoint(self.static, body, (0, 0), (0, 0))
        pivot.max_bias = 0
        pivot.max_force = CUBE_FRICTION_MU * mass * GRAVITY
        gear = pymunk.GearJoint(self.static, body, 0.0, 1.0)
        gear.max_bias = 0
        gear.max_force = CUBE_FRICTION_MU * mass * GRAVITY * size / 2
        self.space.add(body, shape, pivot, gear)
        self.cubes.append(body)
        self._cube_keys.append(body.id)
        self._cube_joints[body] = (pivot, gear)
        self._margins[body.id] = (body, size / 2)
        self._changed()
        return body

    def remove_cube(self, index: int) -> None:
        body = self.cubes.pop(index)
        del self._cube_keys[index]
        del self._margins[body.id]
        self._changed()
        self.space.remove(body, *body.shapes, *self._cube_joints.pop(body))

    def add_robot(self, robot_id: int, pose: Pose, model: RobotModel) -> RobotBody:
        body = pymunk.Body(
            model.mass_kg, pymunk.moment_for_circle(model.mass_kg, 0, model.radius_m)
        )
        body.position = (pose.x, pose.y)
        body.angle = pose.theta
        shape = pymunk.Circle(body, model.radius_m)
        shape.friction = 0.4
        shape.elasticity = 0.0
        shape.filter = pymunk.ShapeFilter(categories=CAT_ROBOT)
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0
        grip = pymunk.GrooveJoint(control, body, (-GROOVE_HALF_M, 0), (GROOVE_HALF_M, 0), (0, 0))
        grip.max_bias = 0
        self.space.add(body, shape, control, pivot, gear, grip)
        robot = RobotBody(body, control, shape, pivot, gear, grip, model, body.id)
        robot.set_traction(model.drive_force_n)
        self.robots[robot_id] = robot
        self._margins[body.id] = (body, model.radius_m)
        self._changed()
        return robot

    def overlap(self, pose: Pose, radius: float) -> str | None:
        """What a disc of `radius` at `pose` would overlap ("robot 3", "cube 7", "a wall"),
        or None: a body spawned into another is shot out of it by the solver."""
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = (pose.x, pose.y)
        probe = pymunk.Circle(body, radius)
        probe.cache_bb()
        robots = {r.shape: rid for rid, r in self.robots.items()}
        for hit in self.space.shape_query(probe):
            if not any(p.distance < -OVERLAP_TOLERANCE_M for p in hit.contact_point_set.points):
                continue  # touching is not overlapping
            if hit.shape in robots:
                return f"robot {robots[hit.shape]}"
            if hit.shape.body in self.cubes:
                return f"cube {self.cubes.index(hit.shape.body)}"
            return "a wall"
        return None

    def remove_robot(self, robot_id: int) -> None:
        r = self.robots.pop(robot_id)
        del self._margins[r.body.id]
        self._changed()
        self.space.remove(r.body, r.shape, r.control, r.pivot, r.gear, r.grip)

    def make_inert(self, robot_id: int) -> None:
        """A dead robot: motors off, it stays where it died and only floor friction holds it."""
        r = self.robots[robot_id]
        r.drive(0.0, 0.0)
        # Geared motors that lose power hold the wheels: the body stops where it is.
        r.body.velocity = (0.0, 0.0)
        r.body.angular_velocity = 0.0
        r.set_traction(ROBOT_FLOOR_MU * r.model.mass_kg * GRAVITY)
        self.version += 1

    def revive(self, robot_id: int) -> None:
        r = self.robots[robot_id]
        r.set_traction(r.model.drive_force_n)
        self.version += 1

    def _changed(self) -> None:
        """A body came or went: the batch read's order is stale until the next step."""
        self._order = None
        self.version += 1

    def step(self, dt: float) -> None:
        """Advance dt seconds in fixed substeps, then keep every body inside the arena."""
        sub = dt / SUBSTEPS
        for _ in range(SUBSTEPS):
            self.space.step(sub)
        self._read_bodies()
        self._contain()

    def _read_bodies(self) -> None:
        """Every body's id, angle, position and velocities, in one `pymunk.batch` call."""
        self._batch.clear()
        pymunk.batch.get_space_bodies(self.space, BATCH_FIELDS, self._batch)
        ids = np.frombuffer(self._batch.int_buf(), dtype=np.int64).copy()
        # Copied: the buffer's memory is reused by the next read.
        floats = np.frombuffer(self._batch.float_buf(), dtype=np.float64)
        self._state = floats.reshape(len(ids), -1).copy()
        if self._order is None or not np.array_equal(self._order.ids, ids):
            size = (self.scenario.width, self.scenario.height)
            self._order = _Order.of(ids, self._margins, size)

    def _contain(self) -> None:
        """Last line of defence: no speed ever tunnels a body through the border walls.

        Only a body that is out is written (writing a body wakes it), and its row of the
        batch is corrected with it."""
        assert self._order is not None
        xy = self._state[:, 1:3]
        out = (xy < self._order.low) | (xy > self._order.high)
        if not out.any():
            return
        w, h = self.scenario.width, self.scenario.height
        for index in np.flatnonzero(out.any(axis=1)):
            body, m = self._margins[int(self._order.ids[index])]
            x, y = body.position
            cx = min(max(x, m), w - m)
            cy = min(max(y, m), h - m)
            body.position = (cx, cy)
            vx, vy = body.velocity
            body.velocity = (0.0 if cx != x else vx, 0.0 if cy != y else vy)
            self._state[index, 1:5] = (cx, cy, *body.velocity)

    def _row(self, robot_id: int) -> int | None:
        """The robot body's row of the last step's batch read, None if it has none yet."""
        return None if self._order is None else self._order.row.get(self.robots[robot_id].key)

    def drive(self, robot_id: int, v: float, w: float) -> None:
        """`RobotBody.drive`, with the pose from the last step's batch read when it has one."""
        row = self._row(robot_id)
        if row is None:
            self.robots[robot_id].drive(v, w)
            return
        heading, x, y = self._state[row, :3]
        self.robots[robot_id].drive(v, w, (float(x), float(y), float(heading)))

    def motion(self, robot_ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Forward speed (m/s) and turn rate (rad/s) of these robots' bodies after the last
        step, as the wheel encoders measure them."""
        assert self._order is not None
        rows = [self._order.row[self.robots[rid].key] for rid in robot_ids]
        angle, vx, vy, w = self._state[rows][:, [0, 3, 4, 5]].T
        return vx * np.cos(angle) + vy * np.sin(angle), w

    def cube_poses(self) -> list[Pose]:
        return [Pose(x, y, theta) for x, y, theta in self.cube_array().tolist()]

    def cube_array(self) -> np.ndarray:
        """(N, 3) x, y, theta of every cube, in the order of `cubes`: from the last step's
        batch read when every cube is in it."""
        if self._order is not None and all(k in self._order.row for k in self._cube_keys):
            rows = [self._order.row[key] for key in self._cube_keys]
            return self._state[rows][:, [1, 2, 0]]
        return np.array([(*b.position, b.angle) for b in self.cubes], float).reshape(-1, 3)

    def robot_pose(self, robot_id: int) -> Pose:
        row = self._row(robot_id)
        if row is None:
            b = self.robots[robot_id].body
            return Pose(b.position.x, b.position.y, b.angle)
        theta, x, y = self._state[row, :3]
        return Pose(float(x), float(y), float(theta))
