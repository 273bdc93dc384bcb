"""The pymunk arena: walls, cubes and robot bodies, top-down with zero gravity.

Floor friction is modelled as in pymunk's ``examples/tank.py``: every moving body is
tied to a body that does not move (cubes) or to a kinematic control body (robots) by a
pivot joint and a gear joint with ``max_bias = 0``, so the joints only remove relative
velocity, with a force limit.  For a robot the limit is its drive force, so it can push
a cube but not a wall; for a cube it is Coulomb friction, mu * m * g.

Wheels grip far harder across the heading than along it: along it only the drive force
moves the robot, across it the tyres must slide on the floor.  The pivot joint's limit is
the same in every direction, so each substep also takes the sideways slip off a robot's
velocity, up to the rest of its tyres' friction (`RobotBody.hold_sideways`).  Without it
one robot shoved another sideways at 2 N, a motion the shoved robot's wheels never
measured: its dead reckoning drifted half a metre and its cluster point went behind a
wall (docs/decisions.md, "Wheels do not slide sideways").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk

from world.model import Pose, RobotModel, Scenario

GRAVITY = 9.81
CUBE_FRICTION_MU = 0.5
ROBOT_FLOOR_MU = 0.8
WALL_RADIUS = 0.05
SUBSTEPS = 4
CAT_WALL, CAT_CUBE, CAT_ROBOT = 0b001, 0b010, 0b100


@dataclass
class RobotBody:
    """One robot in the space: the body that collides and the control body that drags it."""

    body: pymunk.Body
    control: pymunk.Body
    shape: pymunk.Circle
    pivot: pymunk.PivotJoint
    gear: pymunk.GearJoint
    model: RobotModel

    def drive(self, v: float, w: float) -> None:
        """Ask the wheels for forward speed v (m/s) and turn rate w (rad/s)."""
        heading = self.body.angle
        self.control.velocity = (v * math.cos(heading), v * math.sin(heading))
        self.control.angular_velocity = w

    def set_traction(self, force: float) -> None:
        """Wheel force: the drive force when alive, floor friction when inert."""
        self.pivot.max_force = force
        self.gear.max_force = force * self.model.radius_m

    def hold_sideways(self, dt: float) -> None:
        """Take the sideways slip off the body's velocity, as far as the tyres' friction
        beyond the pivot's own limit can in `dt`: a robot slides sideways only when pushed
        harder than mu * m * g."""
        extra = ROBOT_FLOOR_MU * self.model.mass_kg * GRAVITY - self.pivot.max_force
        if extra <= 0.0:
            return
        heading = self.body.angle
        nx, ny = -math.sin(heading), math.cos(heading)
        vx, vy = self.body.velocity
        slip = vx * nx + vy * ny
        limit = extra * dt / self.model.mass_kg
        held = max(-limit, min(limit, slip))
        self.body.velocity = (vx - held * nx, vy - held * ny)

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
        self.static = self.space.static_body
        self.cubes: list[pymunk.Body] = []
        self._cube_joints: dict[pymunk.Body, tuple[pymunk.Constraint, pymunk.Constraint]] = {}
        self.robots: dict[int, RobotBody] = {}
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
        self._cube_joints[body] = (pivot, gear)
        return body

    def remove_cube(self, index: int) -> None:
        body = self.cubes.pop(index)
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
        self.space.add(body, shape, control, pivot, gear)
        robot = RobotBody(body, control, shape, pivot, gear, model)
        robot.set_traction(model.drive_force_n)
        self.robots[robot_id] = robot
        return robot

    def remove_robot(self, robot_id: int) -> None:
        r = self.robots.pop(robot_id)
        self.space.remove(r.body, r.shape, r.control, r.pivot, r.gear)

    def make_inert(self, robot_id: int) -> None:
        """A dead robot: motors off, it stays where it died and only floor friction holds it."""
        r = self.robots[robot_id]
        r.drive(0.0, 0.0)
        # Geared motors that lose power hold the wheels: the body stops where it is.
        r.body.velocity = (0.0, 0.0)
        r.body.angular_velocity = 0.0
        r.set_traction(ROBOT_FLOOR_MU * r.model.mass_kg * GRAVITY)

    def revive(self, robot_id: int) -> None:
        r = self.robots[robot_id]
        r.set_traction(r.model.drive_force_n)

    def step(self, dt: float) -> None:
        """Advance dt seconds in fixed substeps, then keep every body inside the arena."""
        sub = dt / SUBSTEPS
        for _ in range(SUBSTEPS):
            for robot in self.robots.values():
                robot.hold_sideways(sub)
            self.space.step(sub)
        self._contain()

    def _contain(self) -> None:
        """Last line of defence: no speed ever tunnels a body through the border walls."""
        w, h = self.scenario.width, self.scenario.height
        half = self.scenario.cube_size / 2
        bodies = [(b, half) for b in self.cubes]
        bodies += [(r.body, r.model.radius_m) for r in self.robots.values()]
        for body, margin in bodies:
            x, y = body.position
            cx = min(max(x, margin), w - margin)
            cy = min(max(y, margin), h - margin)
            if (cx, cy) != (x, y):
                body.position = (cx, cy)
                vx, vy = body.velocity
                body.velocity = (0.0 if cx != x else vx, 0.0 if cy != y else vy)

    def cube_poses(self) -> list[Pose]:
        return [Pose(b.position.x, b.position.y, b.angle) for b in self.cubes]

    def robot_pose(self, robot_id: int) -> Pose:
        b = self.robots[robot_id].body
        return Pose(b.position.x, b.position.y, b.angle)
