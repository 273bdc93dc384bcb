"""From a robot's own frame to the arena: where a robot's beliefs really are.

A robot knows places only in its own frame, the one its dead reckoning (odometry) lives
in; after it adopts a cluster point that frame is re-based so the cluster point is its
origin (thesis 6.1.1).  The world knows, for each robot, both the true pose p = (px, py, pθ)
in the arena and the odometry pose o = (ox, oy, oθ) in the robot's frame (both are in
`observe/truth`).  Taking the robot's belief about itself as exact at this instant fixes
the one rigid transform T from its frame to the arena that maps o onto p:

    φ    = pθ − oθ                          (how far the frame is turned)
    T(q) = (px, py) + R(φ) · (q − (ox, oy))   with R(φ) = [[cos φ, −sin φ], [sin φ, cos φ]]

So a believed point q is drawn where the robot would find it if it drove there by its own
odometry from now on without further drift.  As odometry drifts, the drawn point wanders
in the arena, which is exactly what the viewer should show.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def own_to_arena(
    true_pose: Sequence[float], odometry: Sequence[float], point: Sequence[float]
) -> tuple[float, float]:
    """Arena coordinates of `point`, given in the robot's own frame (see the module doc)."""
    px, py, pth = true_pose
    ox, oy, oth = odometry
    phi = pth - oth
    c, s = math.cos(phi), math.sin(phi)
    dx, dy = point[0] - ox, point[1] - oy
    return px + c * dx - s * dy, py + s * dx + c * dy
