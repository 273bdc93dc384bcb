"""The cluster point (thesis 6.1.1, 6.2.2): the origin of the robot's global frame.

Adopting a new cluster point re-bases the frame, so that the robot keeps pushing to
(0, 0); the centre of density seen there later nudges the origin, because dead
reckoning drifts and other robots move the cubes.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from clustering import motion, walls
from clustering.sir import SIR, Pose2
from clustering.vision import HueImage, density_in
from robotics.runtime import Devices

SCAN_HEADINGS_DEG = (-20.0, 0.0, 20.0)
"""The three images of a density estimate (6.2.2)."""
MIN_RADIUS_M = 0.04
"""Extent of a cluster of one cube (half its diagonal), the least a measurement gives."""
HALF_CUBE_M = 0.025
ADJUST_GAIN = 0.5
"""Share of the offset to the centre of density by which the origin moves per estimate
(docs/decisions.md, "The centre of density is weighted by floor area, and the cluster
point moves half-way")."""
OFF_WALL_M = 0.35
"""Least distance of the cluster point from a wall seen near it.  Cubes pushed to a point
nearer a wall gather with too little room behind them for the go-round of 6.2.3, and a
cluster point drifted (dead reckoning) behind a wall has every cube pushed into it."""
ADOPT_MARGIN = 1.1
"""A spot must be this much denser than the own cluster to be adopted (no dithering
between two clusters of about equal size; docs/decisions.md, "A denser spot must beat the
own cluster by 1.1x")."""
OWN_READINGS = 5
"""The own cluster's density is the mean of this many latest readings of it."""


@dataclass
class ClusterPoint:
    known: bool = False
    density: float = 0.0
    adopted_at: float = 0.0
    """Simulated time at which this cluster point was first founded (for the age rule)."""
    radius: float = MIN_RADIUS_M
    """How far round the origin the cluster's cubes lie, as last measured (`Scan.spread`)."""
    readings: deque[float] = field(default_factory=lambda: deque(maxlen=OWN_READINGS))
    """The latest density readings of the own cluster, the founding one first."""

    def holds(self, x: float, y: float) -> bool:
        """Is a cube seen at (x, y) part of the own cluster, to be left where it is (6.2.5)?

        Only if its centre lies half a cube inside the cluster's measured extent (which
        reaches the rim, cube edges included): a cube lying a little apart, even close to
        the cluster point, must still get pushed in, or a gap of one cube could stay for
        ever between it and the cluster that every robot takes for its own; and such a cube
        widens the measured extent whenever it is in view.  Rim cubes get pushed too; such a
        push ends at once, blocked by the cluster (`Pusher`), and compacts it."""
        return self.known and math.hypot(x, y) < self.radius - HALF_CUBE_M

    def takes(self, value: float) -> bool:
        """Does a spot measured at density `value` replace this point (6.2.3 step 3)?
        Case 0 pushes to the largest known cluster (thesis 2.5, 6.2.2)."""
        if value <= 0.0:
            return False
        return not self.known or value > self.density * ADOPT_MARGIN

    async def adopt(
        self,
        d: Devices,
        sir: SIR,
        gx: float,
        gy: float,
        density_value: float,
        founded_at: float,
        radius: float | None = None,
    ) -> None:
        """Make global point (gx, gy) the new origin of a new cluster point."""
        await self._rebase(d, sir, gx, gy)
        self.known, self.density, self.adopted_at = True, density_value, founded_at
        self.readings.clear()
        self.readings.append(density_value)
        if radius is not None:
            self.measured(radius)

    async def _rebase(self, d: Devices, sir: SIR, gx: float, gy: float) -> None:
        """Make global point (gx, gy) the origin of the frame; its heading is kept."""
        state = await d.drive.state()
        await d.drive.set_position(state.x - gx, state.y - gy, state.theta_deg)
        await sir.poll()
        sir.rebased()
        d.telemetry.set_cluster_point((0.0, 0.0))  # the origin of the re-based frame

    def remeasured(self, value: float) -> None:
        """A new density reading of the own cluster (6.2.2): the density is the mean of the
        latest OWN_READINGS.

        One reading varies with the spot it is taken from, and a single outlier kept as
        the density until the robot's next delivery would let no other cluster be taken
        (6.2.3 step 3), even a clearly larger rival; the mean averages it and then forgets
        it (docs/decisions.md, "The own cluster is measured from the fixed distance too")."""
        self.readings.append(value)
        self.density = sum(self.readings) / len(self.readings)

    def measured(self, spread: float) -> None:
        self.radius = max(MIN_RADIUS_M, spread)

    async def shift(self, d: Devices, sir: SIR, gx: float, gy: float) -> tuple[float, float]:
        """Move the origin part of the way towards global point (gx, gy); returns where
        in the old frame the new origin is."""
        return await self.move(d, sir, gx * ADJUST_GAIN, gy * ADJUST_GAIN)

    async def move(self, d: Devices, sir: SIR, gx: float, gy: float) -> tuple[float, float]:
        """Correct the origin to global point (gx, gy), keeping density and age; returns
        (gx, gy).  A correction (the centre of density, 6.2.2, or a wall in view) says the
        dead reckoning drifted, not that the cluster moved, so it is no adoption."""
        await self._rebase(d, sir, gx, gy)
        self.known = True
        return gx, gy

    async def keep_off_walls(
        self, d: Devices, sir: SIR, feet: npt.NDArray[np.float64]
    ) -> tuple[float, float]:
        """Move the origin OFF_WALL_M inside a wall seen near it (`feet`, global frame).

        The robot never knows the arena, but it sees walls (thesis chapter 3), and a
        cluster point on or behind one is wrong: drifted there by dead reckoning, or
        founded on cubes already pushed against it.  Returns where in the old frame the
        new origin is ((0, 0) when it stays)."""
        if not self.known:
            return 0.0, 0.0
        inside = walls.moved_inside(feet, (0.0, 0.0), (sir.pose.x, sir.pose.y), OFF_WALL_M)
        if inside is None:
            return 0.0, 0.0
        return await self.move(d, sir, *inside)


@dataclass(frozen=True)
class Scan:
    density: float
    centre: tuple[float, float] | None
    """Centre of density in the robot's global frame."""
    spread: float = 0.0
    """Extent of the cubes round the centre of density (`DensityEstimate.spread`)."""
    walls: npt.NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.empty((0, 2)))
    """Feet of the walls seen in the three images, in the robot's global frame."""


async def scan_density(d: Devices, sir: SIR) -> Scan:
    """Three images at -20, 0 and +20 degrees from where the robot stands (6.2.2)."""
    images = []
    feet = [np.empty((0, 2))]
    here = 0.0
    for heading in SCAN_HEADINGS_DEG:
        await motion.turn(d, sir, heading - here)
        here = heading
        image = HueImage.of((await d.camera.frame()).image, sir.tables, d.image_filter)
        images.append(image)
        pose = sir.pose
        feet.append(pose.points_to_global(walls.wall_feet_in(image, sir.tables)))
    await motion.turn(d, sir, -here)
    state = await d.drive.state()
    est = density_in(images, sir.tables, SCAN_HEADINGS_DEG)
    seen = np.concatenate(feet)
    if est.centre is None:
        return Scan(est.density, None, walls=seen)
    pose = Pose2(state.x, state.y, state.theta_deg)
    return Scan(est.density, pose.to_global(*est.centre), est.spread, seen)


def angle_at_cube_deg(
    robot: Pose2, cube: tuple[float, float], target: tuple[float, float]
) -> float:
    """Angle between the lines robot-cube and cube-target (the 60 degree rule of 6.2.3)."""
    ax, ay = cube[0] - robot.x, cube[1] - robot.y
    bx, by = target[0] - cube[0], target[1] - cube[1]
    na, nb = math.hypot(ax, ay), math.hypot(bx, by)
    if na < 1e-9 or nb < 1e-9:
        return 0.0
    cos = max(-1.0, min(1.0, (ax * bx + ay * by) / (na * nb)))
    return math.degrees(math.acos(cos))
