"""Static descriptions of the robot hardware and of the arena, shared by world and robots.

Sizes follow the EyeBot of thesis 2.1 and the simulator set-up of 2.2: a round body
(EyeSim models a robot as one circle), an 80x60 camera tilted down at a fixed height,
three PSDs (front, front-left, front-right) and differential drive.  SI units throughout.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from world.errors import ScenarioError

CUBE_RGB = (200, 30, 30)
"""Cube colour; its hue (about 0 degrees, red) is used by nothing else in the arena."""
FLOOR_RGB = (150, 150, 140)
WALL_RGB = (235, 235, 225)
ROBOT_HUES_DEG = (60.0, 120.0, 180.0, 210.0, 240.0, 270.0, 90.0, 150.0)
"""Robot body hues: far from the cube's red so SIR never mistakes a robot for a cube."""


def hue_rgb(hue_deg: float, saturation: float = 0.7, value: float = 0.85) -> tuple[int, int, int]:
    """An RGB colour of the given hue, as the robots' paint."""
    r, g, b = colorsys.hsv_to_rgb((hue_deg % 360) / 360.0, saturation, value)
    return int(r * 255), int(g * 255), int(b * 255)


def robot_hue(robot_id: int) -> float:
    return ROBOT_HUES_DEG[robot_id % len(ROBOT_HUES_DEG)]


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera fixed on the robot (thesis figure 10: image row gives distance)."""

    width: int = 80
    height: int = 60
    hfov_deg: float = 60.0
    mount_height_m: float = 0.10
    tilt_down_deg: float = 24.0
    forward_offset_m: float = 0.04

    @property
    def focal_px(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)


@dataclass(frozen=True)
class PsdModel:
    """Infra-red distance sensors (thesis 2.1): accurate at 10-20 cm, too large when very close."""

    angles_deg: tuple[float, float, float] = (0.0, 40.0, -40.0)
    """Front, front-left, front-right, counter-clockwise positive."""
    max_range_m: float = 0.80
    min_range_m: float = 0.06
    """Below this true distance the reading grows again, as the signal bounces (2.1)."""
    close_overestimate: float = 1.5
    """Reading = min + close_overestimate * (min - true) for true < min."""


@dataclass(frozen=True)
class RobotModel:
    """One EyeBot: body, drive limits and sensors."""

    name: str = "eyebot"
    radius_m: float = 0.06
    wheel_base_m: float = 0.09
    mass_kg: float = 0.8
    max_speed_mps: float = 0.4
    max_omega_rps: float = 4.0
    max_accel_mps2: float = 1.0
    max_alpha_rps2: float = 10.0
    drive_force_n: float = 2.0
    """Force the wheels can apply: enough to push a row of up to five cubes (0.37 N of floor
    friction each, `Scenario.cube_mass`), not a whole cluster, nor a wall; so a push into a
    big cluster stalls, and one into a small group takes cubes off it."""
    camera: CameraModel = field(default_factory=CameraModel)
    psd: PsdModel = field(default_factory=PsdModel)


@dataclass(frozen=True)
class NoiseModel:
    """All sensor and actuator noise, seeded by the world; `off()` gives a noiseless world."""

    encoder_slip: float = 0.01
    """Relative standard deviation of each wheel's measured travel per physics step."""
    compass_sigma_deg: float = 2.0
    psd_sigma_m: float = 0.004
    psd_sigma_rel: float = 0.02
    camera_sigma: float = 4.0
    """Standard deviation of additive pixel noise, in 0-255 units."""

    @staticmethod
    def off() -> NoiseModel:
        return NoiseModel(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    theta: float

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.theta]


@dataclass(frozen=True)
class Wall:
    """An inner wall segment (the arena border is implicit)."""

    x1: float
    y1: float
    x2: float
    y2: float
    thickness: float = 0.02


@dataclass(frozen=True)
class Scenario:
    """Everything needed to build a world: arena, walls, cubes, robot starts, noise."""

    width: float = 2.0
    height: float = 2.0
    cube_size: float = 0.05
    cube_mass: float = 0.075
    """A 5 cm cube of pine (docs/decisions.md, "Drive force 2 N, cubes of 75 g")."""
    cubes: tuple[Pose, ...] = ()
    walls: tuple[Wall, ...] = ()
    robot_starts: dict[int, Pose] = field(default_factory=dict)
    noise: NoiseModel = field(default_factory=NoiseModel)
    wall_height: float = 0.15
    seed: int = 0

    def with_noise(self, noise: NoiseModel) -> Scenario:
        return replace(self, noise=noise)

    def to_json(self) -> dict[str, Any]:
        return {
            "arena": {"width": self.width, "height": self.height, "wall_height": self.wall_height},
            "cube_size": self.cube_size,
            "cube_mass": self.cube_mass,
            "cubes": [c.as_list() for c in self.cubes],
            "walls": [asdict(w) for w in self.walls],
            "robots": {str(k): p.as_list() for k, p in self.robot_starts.items()},
            "noise": asdict(self.noise),
            "seed": self.seed,
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> Scenario:
        """Parse a scenario file's JSON; every field is optional except what it names."""
        try:
            arena = data.get("arena", {})
            noise_fields = {f.name for f in fields(NoiseModel)}
            noise_in = data.get("noise", {})
            unknown = set(noise_in) - noise_fields
            if unknown:
                raise ScenarioError(f"unknown noise settings: {sorted(unknown)}")
            scenario = Scenario(
                width=float(arena.get("width", 2.0)),
                height=float(arena.get("height", 2.0)),
                wall_height=float(arena.get("wall_height", 0.15)),
                cube_size=float(data.get("cube_size", 0.05)),
                cube_mass=float(data.get("cube_mass", 0.075)),
                cubes=tuple(_pose(c) for c in data.get("cubes", [])),
                walls=tuple(
                    Wall(**{k: float(v) for k, v in w.items()}) for w in data.get("walls", [])
                ),
                robot_starts={int(k): _pose(v) for k, v in data.get("robots", {}).items()},
                noise=NoiseModel(**{k: float(v) for k, v in noise_in.items()}),
                seed=int(data.get("seed", 0)),
            )
        except (TypeError, ValueError, AttributeError) as exc:
            raise ScenarioError(f"bad scenario: {exc}") from exc
        scenario.validate()
        return scenario

    def validate(self) -> None:
        values = [self.width, self.height, self.cube_size, self.cube_mass, self.wall_height]
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ScenarioError("arena size, cube size, cube mass and wall height must be positive")
        half = self.cube_size * math.sqrt(2) / 2
        for i, c in enumerate(self.cubes):
            if not (
                half * 0.7 <= c.x <= self.width - half * 0.7
                and half * 0.7 <= c.y <= self.height - half * 0.7
            ):
                raise ScenarioError(f"cube {i} at ({c.x:.3f}, {c.y:.3f}) is outside the arena")


def _pose(value: Any) -> Pose:
    if isinstance(value, dict):
        value = [value["x"], value["y"], value.get("theta", 0.0)]
    if len(value) not in (2, 3):
        raise ScenarioError(f"a pose is [x, y] or [x, y, theta], not {value!r}")
    parts = [float(v) for v in value]
    if not all(math.isfinite(v) for v in parts):
        raise ScenarioError(f"pose {value!r} is not finite")
    return Pose(parts[0], parts[1], parts[2] if len(parts) == 3 else 0.0)
