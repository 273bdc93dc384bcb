"""The RoBIOS VW drive controller, run world-side as RoBIOS ran it in a timer interrupt.

A command sets a target (v, omega) or a motion segment (straight, turn, curve).  Segments
end when the robot's *own* dead reckoning says the distance or angle is covered, so
encoder noise makes the true motion drift, as on a real EyeBot (thesis 2.1).  Stall
detection compares the commanded with the actual wheel motion.

Each robot's controller is plain Python on floats, stepped one robot after the other:
for the swarms this simulator runs, that costs less per physics step than the same logic
as whole-array operations, whose fixed cost per call dominates at a few robots
(docs/decisions.md, "The cost of a physics step").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from world.model import NoiseModel, RobotModel

STALL_MIN_COMMAND_MPS = 0.02
STALL_MIN_COMMAND_RPS = 0.3
STALL_RATIO = 0.25
"""The wheels count as stalled when they turn at less than this share of the command."""
STALL_HOLD_S = 0.25
SEGMENT_TOLERANCE = 1e-4
NOISE_BLOCK = 512
"""Encoder noise is drawn this many values at a time from the robot's own stream."""


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class Odometry:
    """Dead-reckoned pose in the robot's own global frame (thesis 6.1.1)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def advance(self, d_left: float, d_right: float, wheel_base: float) -> None:
        ds = (d_left + d_right) / 2.0
        dth = (d_right - d_left) / wheel_base
        mid = self.theta + dth / 2.0
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.theta = wrap_angle(self.theta + dth)


@dataclass
class Segment:
    """A motion that ends by itself: `kind` is straight, turn or curve."""

    kind: str
    target: float
    """Distance (m) for straight and curve, angle (rad) for turn; the sign gives the direction."""
    speed: float
    omega_per_m: float = 0.0
    covered: float = 0.0

    @property
    def remaining(self) -> float:
        return max(0.0, abs(self.target) - self.covered)


@dataclass
class VWController:
    """Per-robot drive state: command, ramped velocities, odometry and stall flag."""

    model: RobotModel
    noise: NoiseModel
    rng: np.random.Generator
    """The compass's noise."""
    encoder: np.random.Generator
    """The wheel encoders' noise, a stream of their own."""
    odometry: Odometry = field(default_factory=Odometry)
    v_target: float = 0.0
    w_target: float = 0.0
    v_cmd: float = 0.0
    w_cmd: float = 0.0
    segment: Segment | None = None
    stalled: bool = False
    _stall_time: float = 0.0
    _slip: list[float] = field(default_factory=list)

    def set_speed(self, v: float, w: float) -> None:
        """Drive at (v, w) until told otherwise.

        Only a new kind of motion clears the stall state: a robot steering while it pushes
        repeats this command every few tenths of a second, and a blocked pusher that
        cleared it each time would never learn that its wheels are stalled (6.4.2)."""
        v, w = _clip(v, self.model.max_speed_mps), _clip(w, self.model.max_omega_rps)
        same_motion = (
            self.segment is None
            and _sign(v) == _sign(self.v_target)
            and (v != 0.0 or _sign(w) == _sign(self.w_target))
        )
        self.segment = None
        self.v_target, self.w_target = v, w
        if not same_motion:
            self._reset_stall()

    def straight(self, distance: float, speed: float) -> None:
        self._start(Segment("straight", distance, abs(_clip(speed, self.model.max_speed_mps))))

    def turn(self, angle: float, speed: float) -> None:
        self._start(Segment("turn", angle, abs(_clip(speed, self.model.max_omega_rps))))

    def curve(self, distance: float, angle: float, speed: float) -> None:
        per_m = angle / distance if abs(distance) > SEGMENT_TOLERANCE else 0.0
        speed = abs(_clip(speed, self.model.max_speed_mps))
        if per_m:
            # The turn rate is tied to the speed (w = v * per_m), so cap v where w would saturate.
            speed = min(speed, self.model.max_omega_rps / abs(per_m))
        self._start(Segment("curve", distance, speed, per_m))

    def stop(self) -> None:
        self.set_speed(0.0, 0.0)

    @property
    def done(self) -> bool:
        """True when no segment is running and the robot has come to rest."""
        return (
            self.segment is None
            and self.v_target == 0.0
            and self.w_target == 0.0
            and self.v_cmd == 0.0
            and self.w_cmd == 0.0
        )

    @property
    def remaining(self) -> float:
        return self.segment.remaining if self.segment else 0.0

    def _start(self, segment: Segment) -> None:
        self.segment = segment if abs(segment.target) > SEGMENT_TOLERANCE else None
        self._reset_stall()
        if self.segment is None:
            self.v_target = self.w_target = 0.0

    def _reset_stall(self) -> None:
        self.stalled = False
        self._stall_time = 0.0

    def command(self, dt: float) -> tuple[float, float]:
        """The (v, omega) to apply for the next step, honouring ramps and segment ends."""
        seg = self.segment
        if seg is not None:
            sign = 1.0 if seg.target >= 0 else -1.0
            left = seg.remaining
            if seg.kind == "turn":
                w = sign * min(
                    seg.speed, math.sqrt(2 * self.model.max_alpha_rps2 * left), left / dt
                )
                self.v_target, self.w_target = 0.0, w
            else:
                # A curve keeps w = v * per_m at every step, ramps included, so the path is the
                # arc; its acceleration is limited so that w also respects max_alpha.
                per_m = abs(seg.omega_per_m)
                accel = self.model.max_accel_mps2
                if per_m:
                    accel = min(accel, self.model.max_alpha_rps2 / per_m)
                v = sign * min(seg.speed, math.sqrt(2 * accel * left), left / dt)
                self.v_target, self.w_target = v, v * seg.omega_per_m
                if seg.kind == "curve":
                    self.v_cmd = _ramp(self.v_cmd, self.v_target, accel * dt)
                    self.w_cmd = self.v_cmd * seg.omega_per_m
                    return self.v_cmd, self.w_cmd
        self.v_cmd = _ramp(self.v_cmd, self.v_target, self.model.max_accel_mps2 * dt)
        self.w_cmd = _ramp(self.w_cmd, self.w_target, self.model.max_alpha_rps2 * dt)
        return self.v_cmd, self.w_cmd

    def measure(self, v_actual: float, w_actual: float, dt: float) -> None:
        """Feed the true body motion of the last step: encoders, odometry, segment progress, stall."""
        half_b = self.model.wheel_base_m / 2.0
        d_left = (v_actual - w_actual * half_b) * dt
        d_right = (v_actual + w_actual * half_b) * dt
        if self.noise.encoder_slip > 0:
            if not self._slip:
                self._slip = self.encoder.normal(0.0, self.noise.encoder_slip, NOISE_BLOCK).tolist()
            d_left *= 1.0 + self._slip.pop()
            d_right *= 1.0 + self._slip.pop()
        before = self.odometry.theta
        self.odometry.advance(d_left, d_right, self.model.wheel_base_m)
        seg = self.segment
        if seg is not None:
            if seg.kind == "turn":
                seg.covered += abs(wrap_angle(self.odometry.theta - before))
            else:
                seg.covered += abs((d_left + d_right) / 2.0)
            if seg.remaining <= SEGMENT_TOLERANCE:
                self.segment = None
                self.v_target = self.w_target = 0.0
        self._update_stall(v_actual, w_actual, dt)

    def _update_stall(self, v_actual: float, w_actual: float, dt: float) -> None:
        pushing_v = abs(self.v_cmd) >= STALL_MIN_COMMAND_MPS
        pushing_w = abs(self.w_cmd) >= STALL_MIN_COMMAND_RPS
        blocked = (pushing_v and abs(v_actual) < STALL_RATIO * abs(self.v_cmd)) or (
            not pushing_v and pushing_w and abs(w_actual) < STALL_RATIO * abs(self.w_cmd)
        )
        self._stall_time = self._stall_time + dt if blocked else 0.0
        self.stalled = self._stall_time >= STALL_HOLD_S

    def compass(self, true_theta: float) -> float:
        """Heading from the magnetic compass: the true heading plus seeded noise."""
        sigma = math.radians(self.noise.compass_sigma_deg)
        noise = self.rng.normal(0.0, sigma) if sigma > 0 else 0.0
        return wrap_angle(true_theta + noise)


def _sign(value: float) -> int:
    return (value > 0.0) - (value < 0.0)


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _ramp(current: float, target: float, max_delta: float) -> float:
    return current + max(-max_delta, min(max_delta, target - current))
