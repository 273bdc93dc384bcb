"""Drive (thesis 5.3): the VW interface of RoBIOS, with angles in degrees (6.1).

The controller itself runs in the world (as RoBIOS ran it in a timer interrupt); this
class converts units and hides the wire.  `position` is the dead-reckoned pose in the
robot's own global frame (6.1.1), which `set_position` re-bases when the robot adopts a
new cluster point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robotics.link import WorldLink
from robotics.sensed import DriveFields, parse_drive
from robotics.timer import Timer

POLL_S = 0.05


@dataclass(frozen=True)
class DriveState:
    t: float
    done: bool
    remaining: float
    stalled: bool
    x: float
    y: float
    theta_deg: float

    @staticmethod
    def of(d: DriveFields) -> DriveState:
        x, y, th = d.pose
        return DriveState(d.t, d.done, d.remaining, d.stalled, x, y, math.degrees(th))


class Drive:
    def __init__(self, link: WorldLink, timer: Timer) -> None:
        self.link, self.timer = link, timer
        self.last: DriveState | None = None

    async def _cmd(self, cmd: str, **fields: float | list[float]) -> DriveState:
        reply = await self.link.request(
            self.link.keys.drive(self.link.robot_id), {"cmd": cmd, **fields}
        )
        drive = parse_drive(reply.data)
        self.link.note_drive(drive)
        self.last = DriveState.of(drive)
        return self.last

    async def set_speed(self, v: float, omega_deg: float) -> DriveState:
        """Drive at v m/s and omega deg/s (counter-clockwise positive) until told otherwise."""
        return await self._cmd("speed", v=v, w=math.radians(omega_deg))

    async def straight(self, distance: float, speed: float) -> DriveState:
        """Drive `distance` metres (negative: backwards) at `speed` m/s, then stop."""
        return await self._cmd("straight", distance=distance, speed=abs(speed))

    async def turn(self, angle_deg: float, speed_deg: float) -> DriveState:
        """Turn on the spot by `angle_deg` (counter-clockwise positive) at `speed_deg` deg/s."""
        return await self._cmd(
            "turn", angle=math.radians(angle_deg), speed=math.radians(abs(speed_deg))
        )

    async def curve(self, distance: float, angle_deg: float, speed: float) -> DriveState:
        """Drive `distance` metres while turning by `angle_deg` in total."""
        return await self._cmd(
            "curve", distance=distance, angle=math.radians(angle_deg), speed=abs(speed)
        )

    async def stop(self) -> DriveState:
        return await self._cmd("stop")

    async def state(self) -> DriveState:
        """The drive state now: this lockstep round's reading, else asked of the world."""
        sensed = self.link.sensed()
        if sensed is None:
            return await self._cmd("state")
        self.last = DriveState.of(sensed.drive)
        return self.last

    async def done(self) -> bool:
        return (await self.state()).done

    async def remaining(self) -> float:
        return (await self.state()).remaining

    async def stalled(self) -> bool:
        return (await self.state()).stalled

    async def wait(self, timeout: float = 60.0) -> DriveState:
        """Wait (in simulated time) until the current segment is done or the wheels stall."""
        deadline = self.timer.now() + timeout
        while True:
            st = await self.state()
            if st.done or st.stalled or self.timer.now() >= deadline:
                return st
            await self.timer.sleep(POLL_S)

    async def position(self) -> tuple[float, float, float]:
        """(x, y, theta in degrees) in the robot's own global frame."""
        st = await self.state()
        return st.x, st.y, st.theta_deg

    async def set_position(self, x: float, y: float, theta_deg: float) -> DriveState:
        """Re-base the own frame: from now on the robot is at (x, y, theta_deg) in it."""
        return await self._cmd("set_pose", pose=[x, y, math.radians(theta_deg)])

    async def compass(self) -> float:
        """Magnetic compass heading in degrees (world-fixed, noisy)."""
        sensed = self.link.sensed()
        if sensed is not None:
            return math.degrees(sensed.compass)
        reply = await self.link.request(self.link.keys.sensor(self.link.robot_id, "compass"))
        return math.degrees(reply.data["heading"])
