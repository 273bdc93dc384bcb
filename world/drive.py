"""The RoBIOS VW drive controller, run world-side as RoBIOS ran it in a timer interrupt.

A command sets a target (v, omega) or a motion segment (straight, turn, curve).  Segments
end when the robot's *own* dead reckoning says the distance or angle is covered, so
encoder noise makes the true motion drift, as on a real EyeBot (thesis 2.1).  Stall
detection compares the commanded with the actual wheel motion.

Every robot's controller is one row of a `DriveBank`, so a physics step commands and
measures all robots in a few whole-array operations (DESIGN, "Cost model");
`VWController` is one robot's handle on its row, with the RoBIOS calls.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from world.model import NoiseModel, RobotModel

STALL_MIN_COMMAND_MPS = 0.02
STALL_MIN_COMMAND_RPS = 0.3
STALL_RATIO = 0.25
"""The wheels count as stalled when they turn at less than this share of the command."""
STALL_HOLD_S = 0.25
SEGMENT_TOLERANCE = 1e-4
NONE, STRAIGHT, TURN, CURVE = 0, 1, 2, 3
KIND_NAMES = {STRAIGHT: "straight", TURN: "turn", CURVE: "curve"}
NOISE_BLOCK = 256
"""Encoder noise is drawn this many steps ahead, per robot, from the robot's own stream."""
Floats = npt.NDArray[np.float64]
_NO_ROWS = np.zeros(0, dtype=np.intp)
_TINY = 1e-12
"""Guards a curve's turn per metre against 0 (a straight): its limit is then max_accel."""

FIELDS = (
    "x", "y", "theta",  # odometry: the dead-reckoned pose in the robot's own frame (6.1.1)
    "v_target", "w_target", "v_cmd", "w_cmd",
    "target", "speed", "per_m", "covered", "stall_time",
)  # fmt: skip
"""Float columns of a bank.  `target` is the segment's distance (m, straight and curve) or
angle (rad, turn), signed by direction; `per_m` is a curve's turn per metre."""


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


class DriveBank:
    """The drive state of every robot of one world, a row each."""

    def __init__(self, model: RobotModel, noise: NoiseModel, capacity: int = 8) -> None:
        self.model, self.noise = model, noise
        self.rows: dict[int, int] = {}
        """Robot id -> row."""
        self.columns: dict[str, Floats] = {}
        self.kind = np.zeros(0, dtype=np.int8)
        self.stalled = np.zeros(0, dtype=bool)
        self._slip = np.zeros((0, NOISE_BLOCK, 2))
        self._slip_at = NOISE_BLOCK
        """The column of the noise block the next step uses."""
        self._encoders: list[np.random.Generator | None] = []
        self._grow(capacity)

    def _grow(self, capacity: int) -> None:
        old = len(self.kind)
        extra = capacity - old
        for name in FIELDS:
            self.columns[name] = np.concatenate(
                [self.columns.get(name, np.zeros(0)), np.zeros(extra)]
            )
        self.kind = np.concatenate([self.kind, np.zeros(extra, dtype=np.int8)])
        self.stalled = np.concatenate([self.stalled, np.zeros(extra, dtype=bool)])
        self._slip = np.concatenate([self._slip, np.zeros((extra, NOISE_BLOCK, 2))])
        self._encoders += [None] * extra

    def add(
        self, robot_id: int, rng: np.random.Generator, encoder: np.random.Generator
    ) -> VWController:
        """A fresh controller for `robot_id`: `rng` for its compass, `encoder` for its wheels."""
        used = set(self.rows.values())
        row = next((r for r in range(len(self.kind)) if r not in used), len(self.kind))
        if row == len(self.kind):
            self._grow(2 * len(self.kind))
        for column in self.columns.values():
            column[row] = 0.0
        self.kind[row], self.stalled[row] = NONE, False
        self._encoders[row] = encoder
        self._slip[row] = encoder.normal(0.0, self.noise.encoder_slip, (NOISE_BLOCK, 2))
        self.rows[robot_id] = row
        return VWController(self, row, rng)

    def remove(self, robot_id: int) -> None:
        row = self.rows.pop(robot_id)
        self._encoders[row] = None

    def command(self, dt: float) -> tuple[Floats, Floats]:
        """Every row's (v, omega) for the next step, honouring ramps and segment ends.

        Written for few whole-array operations: their count, not the rows, sets the cost."""
        m, c, kind = self.model, self.columns, self.kind
        curves = _NO_ROWS
        if kind.any():
            # A segment's speed falls off as it ends: at most what stops it in time.
            seg = np.flatnonzero(kind)
            turn = kind[seg] == TURN
            target, per_m = c["target"][seg], c["per_m"][seg]
            left = np.maximum(np.abs(target) - c["covered"][seg], 0.0)
            # A curve keeps w = v * per_m at every step, ramps included, so the path is the
            # arc; its acceleration is limited so that w also respects max_alpha.
            accel = np.minimum(
                m.max_accel_mps2, m.max_alpha_rps2 / np.maximum(np.abs(per_m), _TINY)
            )
            limit = np.where(turn, m.max_alpha_rps2, accel)
            speed = np.minimum(np.minimum(c["speed"][seg], np.sqrt(2.0 * limit * left)), left / dt)
            speed = np.where(target >= 0.0, speed, -speed)
            c["v_target"][seg] = np.where(turn, 0.0, speed)
            c["w_target"][seg] = np.where(turn, speed, speed * per_m)
            curves = seg[kind[seg] == CURVE]
            curve_v = _ramp(
                c["v_cmd"][curves], c["v_target"][curves], accel[kind[seg] == CURVE] * dt
            )
        c["v_cmd"] += _step_towards(c["v_target"] - c["v_cmd"], m.max_accel_mps2 * dt)
        c["w_cmd"] += _step_towards(c["w_target"] - c["w_cmd"], m.max_alpha_rps2 * dt)
        if len(curves):
            c["v_cmd"][curves] = curve_v
            c["w_cmd"][curves] = curve_v * c["per_m"][curves]
        return c["v_cmd"], c["w_cmd"]

    def measure(
        self, rows: npt.NDArray[np.intp], v_actual: Floats, w_actual: Floats, dt: float
    ) -> None:
        """Feed the true body motion of the last step to `rows`: encoders, odometry, segment
        progress, stall."""
        if len(rows) == 0:
            return
        m, c = self.model, self.columns
        turning = w_actual * (m.wheel_base_m / 2.0)
        d_left, d_right = (v_actual - turning) * dt, (v_actual + turning) * dt
        if self.noise.encoder_slip > 0:
            slip = self._draw_slip(rows)
            d_left *= 1.0 + slip[:, 0]
            d_right *= 1.0 + slip[:, 1]
        before = c["theta"][rows]
        ds = (d_left + d_right) * 0.5
        dth = (d_right - d_left) / m.wheel_base_m
        mid = before + dth * 0.5
        c["x"][rows] += ds * np.cos(mid)
        c["y"][rows] += ds * np.sin(mid)
        theta = _wrap(before + dth)
        c["theta"][rows] = theta
        kind = self.kind[rows]
        if kind.any():
            progress = np.where(kind == TURN, np.abs(_wrap(theta - before)), np.abs(ds))
            covered = c["covered"][rows] + np.where(kind != NONE, progress, 0.0)
            c["covered"][rows] = covered
            ended = rows[
                (kind != NONE) & (np.abs(c["target"][rows]) - covered <= SEGMENT_TOLERANCE)
            ]
            self.kind[ended] = NONE
            c["v_target"][ended] = c["w_target"][ended] = 0.0
        v_cmd, w_cmd = np.abs(c["v_cmd"][rows]), np.abs(c["w_cmd"][rows])
        pushing_v = v_cmd >= STALL_MIN_COMMAND_MPS
        blocked = np.where(
            pushing_v,
            np.abs(v_actual) < STALL_RATIO * v_cmd,
            (w_cmd >= STALL_MIN_COMMAND_RPS) & (np.abs(w_actual) < STALL_RATIO * w_cmd),
        )
        stall_time = np.where(blocked, c["stall_time"][rows] + dt, 0.0)
        c["stall_time"][rows] = stall_time
        self.stalled[rows] = stall_time >= STALL_HOLD_S

    def _draw_slip(self, rows: npt.NDArray[np.intp]) -> Floats:
        """One (left, right) encoder slip per row.  Every robot's own stream fills its row of
        a block NOISE_BLOCK steps ahead; all rows are refilled together when it is used up."""
        if self._slip_at >= NOISE_BLOCK:
            for row in self.rows.values():
                encoder = self._encoders[row]
                assert encoder is not None
                self._slip[row] = encoder.normal(0.0, self.noise.encoder_slip, (NOISE_BLOCK, 2))
            self._slip_at = 0
        slip = self._slip[rows, self._slip_at]
        self._slip_at += 1
        return slip


class Odometry:
    """Dead-reckoned pose in the robot's own global frame (thesis 6.1.1): a view of its row."""

    def __init__(self, bank: DriveBank, row: int) -> None:
        self._c, self._row = bank.columns, row

    @property
    def x(self) -> float:
        return float(self._c["x"][self._row])

    @x.setter
    def x(self, value: float) -> None:
        self._c["x"][self._row] = value

    @property
    def y(self) -> float:
        return float(self._c["y"][self._row])

    @y.setter
    def y(self, value: float) -> None:
        self._c["y"][self._row] = value

    @property
    def theta(self) -> float:
        return float(self._c["theta"][self._row])

    @theta.setter
    def theta(self, value: float) -> None:
        self._c["theta"][self._row] = value


class VWController:
    """One robot's drive: the RoBIOS VW calls on its row of the bank."""

    def __init__(self, bank: DriveBank, row: int, rng: np.random.Generator) -> None:
        self.bank, self.row, self.rng = bank, row, rng
        self.model = bank.model
        self.odometry = Odometry(bank, row)

    def _get(self, name: str) -> float:
        return float(self.bank.columns[name][self.row])

    def _set(self, name: str, value: float) -> None:
        self.bank.columns[name][self.row] = value

    @property
    def v_target(self) -> float:
        return self._get("v_target")

    @property
    def w_target(self) -> float:
        return self._get("w_target")

    @property
    def v_cmd(self) -> float:
        return self._get("v_cmd")

    @v_cmd.setter
    def v_cmd(self, value: float) -> None:
        self._set("v_cmd", value)

    @property
    def w_cmd(self) -> float:
        return self._get("w_cmd")

    @w_cmd.setter
    def w_cmd(self, value: float) -> None:
        self._set("w_cmd", value)

    @property
    def stalled(self) -> bool:
        return bool(self.bank.stalled[self.row])

    @property
    def segment(self) -> str | None:
        """The running motion segment (straight, turn or curve), None if there is none."""
        return KIND_NAMES.get(int(self.bank.kind[self.row]))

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
        self.bank.kind[self.row] = NONE
        self._set("v_target", v)
        self._set("w_target", w)
        if not same_motion:
            self._reset_stall()

    def straight(self, distance: float, speed: float) -> None:
        self._start(STRAIGHT, distance, abs(_clip(speed, self.model.max_speed_mps)))

    def turn(self, angle: float, speed: float) -> None:
        self._start(TURN, angle, abs(_clip(speed, self.model.max_omega_rps)))

    def curve(self, distance: float, angle: float, speed: float) -> None:
        per_m = angle / distance if abs(distance) > SEGMENT_TOLERANCE else 0.0
        speed = abs(_clip(speed, self.model.max_speed_mps))
        if per_m:
            # The turn rate is tied to the speed (w = v * per_m), so cap v where w would saturate.
            speed = min(speed, self.model.max_omega_rps / abs(per_m))
        self._start(CURVE, distance, speed, per_m)

    def stop(self) -> None:
        self.set_speed(0.0, 0.0)

    @property
    def done(self) -> bool:
        """True when no segment is running and the robot has come to rest."""
        return self.segment is None and all(
            self._get(name) == 0.0 for name in ("v_target", "w_target", "v_cmd", "w_cmd")
        )

    @property
    def remaining(self) -> float:
        if self.segment is None:
            return 0.0
        return max(0.0, abs(self._get("target")) - self._get("covered"))

    def _start(self, kind: int, target: float, speed: float, per_m: float = 0.0) -> None:
        running = abs(target) > SEGMENT_TOLERANCE
        self.bank.kind[self.row] = kind if running else NONE
        for name, value in (
            ("target", target),
            ("speed", speed),
            ("per_m", per_m),
            ("covered", 0.0),
        ):
            self._set(name, value)
        self._reset_stall()
        if not running:
            self._set("v_target", 0.0)
            self._set("w_target", 0.0)

    def _reset_stall(self) -> None:
        self.bank.stalled[self.row] = False
        self._set("stall_time", 0.0)

    def compass(self, true_theta: float) -> float:
        """Heading from the magnetic compass: the true heading plus seeded noise."""
        sigma = math.radians(self.bank.noise.compass_sigma_deg)
        noise = self.rng.normal(0.0, sigma) if sigma > 0 else 0.0
        return wrap_angle(true_theta + noise)


def _wrap(a: Floats) -> Floats:
    return np.arctan2(np.sin(a), np.cos(a))


def _sign(value: float) -> int:
    return (value > 0.0) - (value < 0.0)


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _step_towards(gap: Floats, max_delta: Floats | float) -> Floats:
    """`gap` bounded to +-max_delta: one step of a ramp."""
    return np.minimum(np.maximum(gap, -max_delta), max_delta)


def _ramp(current: Floats, target: Floats, max_delta: Floats | float) -> Floats:
    return current + _step_towards(target - current, max_delta)
