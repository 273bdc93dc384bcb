"""Pusher (thesis 6.2.3, figure 11): approach a cube and push it to the cluster point.

Steps, as numbered in the thesis:
1. the cube's distance comes from SIR's sighting;
2. move to a fixed distance from the cube;
3. estimate the density there, and if this spot is denser than the own cluster point,
   adopt it as the new cluster point and abort the approach (`ClusterPoint.takes`; the
   age rule keeps its first point instead); a reading taken elsewhere than at that fixed
   distance counts for nothing (6.2.2);
4. if the angle between the lines robot-cube and cube-cluster point is below 60 degrees,
   go straight for the cube and push;
5. otherwise move closer, to about one robot length;
6. choose from the PSDs whether to drive round the cube on the left or the right;
7. drive round it until an obstacle is in front or robot, cube and cluster point line up;
8. if stopped by an obstacle with the cluster point behind, drive round the other way;
   still not lined up within 60 degrees, leave the cube (see `_go_round`);
9. push the cube along a curve to the cluster point.
A cube with too little room behind it for steps 5 to 8, near a wall, is pushed along the
wall first and off it at a shallow angle: the re-designed approach of thesis chapter 8
(`clustering.walls`).  On the way the robot looks for a second cube in its path and for
the next wall ahead of a leg, and it leaves a cube near a wall to another robot already
at it (`clustering.bodies`), since each of these loses cubes to the walls
(docs/decisions.md, "Pushing near walls").  A
robot the camera shows in the way of a push is waited for, and if it stays, the cube is
left and the robot avoided (thesis 5.3).  While pushing, a cube that is no longer in front
(PSD and camera) is lost; the robot backs up and looks 20 degrees to either side to find
it again, or gives up.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from clustering import bodies, motion, walls
from clustering.behavior import Behavior, Result, Status
from clustering.cluster import ClusterPoint, angle_at_cube_deg, scan_density
from clustering.sir import SIR, CubeEstimate, Pose2
from clustering.vision import HueImage
from robotics.runtime import Devices

log = logging.getLogger("swarm.robot")
APPROACH_M = 0.30
"""The fixed distance of step 2, from which every density estimate is taken (6.2.2)."""
APPROACH_TOLERANCE_M = 0.06
"""A density reading counts only from this near the fixed distance (6.2.2: "the density
is highly dependent on the distance from the cubes")."""
APPROACH_LEG_M = 0.25
APPROACH_LEGS = 6
"""Legs of the approach: enough for a cube seen at the far end of the camera's range."""
ROBOT_LENGTH_M = 0.15
ALIGNED_DEG = 60.0
LINED_UP_DEG = 15.0
ARC_STEP_DEG = 20.0
SPEED = 0.15
PUSH_SPEED = 0.12
STEER_GAIN = 1.5
MAX_STEER_DEG = 35.0
ARRIVE_M = 0.14
"""Robot centre this close to the cluster point: the pushed cube is on it."""
CLUSTER_BLOCKS_M = 0.45
"""Stalled this close to the cluster point: the cluster's cubes are too many to push on."""
CONTACT_M = 0.06 + 0.025 + 0.005
"""Robot radius plus half a cube: the centre distance at which the robot touches the cube."""
POSSESSION_PSD_M = 0.18
POSSESSION_SIGHT_M = 0.16
LOST_CHECKS = 3
"""While pushing, the cube is held if the front PSD reads under POSSESSION_PSD_M or a cube
is sighted within POSSESSION_SIGHT_M, and lost after LOST_CHECKS checks in a row with
neither: the level PSDs cannot do the inclined PSD's check of thesis 6.2.3 alone
(docs/decisions.md, "A pushed cube is checked by the front PSD and the camera")."""
REDETECT_DEG = 20.0
RELOCATE_M = 0.15
"""A cube sighted again this near where it was seen counts as the one looked for: two
sightings of a cube agree to a few centimetres.  A neighbour this near would do as well;
a cube farther off is another errand."""
LOST_CUBE_M = 0.25
"""A cube lost while pushing was at the robot's front then; it has slid at most this far."""
BACK_OFF_M = 0.20
CIRCLE_CLEAR_M = 0.10
"""Going round a cube, anything this near on a front or front-side PSD ends the circle:
a cube beside the circled one would be swept along, perhaps into a wall
(docs/decisions.md, "Where wall cubes come from, and two fixes").  The
PSDs read too far below 6 cm (thesis 2.1), so a tighter threshold would miss it."""
WAYPOINT_CLEAR_M = 0.08
"""Driving to a waypoint round a cube near a wall, an obstacle this near ends the move."""
OFF_WALL_LEGS = 4
"""Legs of the push off a wall: a cube just off it needs three (`walls.plan_along_wall`)."""
ROBOT_AT_CUBE_M = 0.35
"""Another robot whose centre is this near the cube is at it: a Pusher stands 0.30 m off
for its density estimate (step 2), and nearer while it goes round or pushes."""
CROWDED_WALL_M = 0.25
"""A cube this near a wall, with another robot at it, is left to that robot: a push off
the wall (`walls.ROOM_M`) or a go-round at one robot length could both reach the wall.
It holds cubes about 0.2 m off a wall, which two Pushers lose to it; at 0.35 m the rule
would also leave cubes a robot merely drives past, as in the small arena, where most cubes
are that near (docs/decisions.md, "A cube near a wall is left to the robot already at
it")."""
PATH_AHEAD_M = 0.30
"""A robot whose centre is this near ahead is in the way of a push: the pushed cube's far
side is 0.115 m ahead of the pusher's centre, the other robot's back touches it with its
centre at 0.175 m, and the push closes the rest in about a second, three camera frames."""
PATH_HALF_M = 0.12
"""Two body radii: a robot whose centre is farther than this beside the path is missed."""
GIVE_WAY_S = 6.0
"""How long a Pusher stands for a robot in its way to move off (most robots in the way
are exploring and pass in a second or two) before it leaves the cube and avoids."""
PUSH_TIMEOUT_S = 90.0
"""Longest push (step 9); pushing across the whole arena takes about 25 s, so a push that
goes on longer is stuck somehow, and the robot had better explore again."""


class Pusher(Behavior):
    name = "Pusher"

    def __init__(
        self, d: Devices, sir: SIR, cluster: ClusterPoint, status: Status, rng: np.random.Generator
    ) -> None:
        self.d, self.sir, self.cluster, self.status, self.rng = d, sir, cluster, status, rng

    async def run(self) -> Result:
        cube = self.sir.cube
        if cube is None:
            return Result.GAVE_UP
        cube = await self._approach(cube)  # steps 1 and 2
        if cube is None:
            return Result.GAVE_UP
        scan = await scan_density(self.d, self.sir)  # step 3
        fixed = self._at_fixed_distance(cube)
        log.debug(
            "robot %d: cube at (%.2f, %.2f), density here %.3f%s, own %.3f",
            self.d.robot_id,
            cube.x,
            cube.y,
            scan.density,
            "" if fixed else " (not from the fixed distance)",
            self.cluster.density,
        )
        if fixed and self.cluster.takes(scan.density):
            gx, gy = scan.centre or (cube.x, cube.y)
            await self.cluster.adopt(
                self.d, self.sir, gx, gy, scan.density, self.d.timer.now(), scan.spread
            )
            self.status.density = scan.density
            await self.cluster.keep_off_walls(self.d, self.sir, scan.walls - (gx, gy))
            return Result.NEW_CLUSTER
        ox, oy = await self.cluster.keep_off_walls(self.d, self.sir, scan.walls)
        cube = await self._relocate((cube.x - ox, cube.y - oy))
        if cube is None:
            return Result.GAVE_UP
        try:
            wall, crowded = await self._wall_behind(cube)
        except walls.Corner:
            return await self._leave(cube, "in a corner")
        if crowded:
            return await self._leave(cube, "near a wall, with another robot at it")
        if wall is not None:
            off = await self._off_the_wall(cube, wall)
            if isinstance(off, Result):
                return off
            cube = off
        if angle_at_cube_deg(self.sir.pose, (cube.x, cube.y), (0.0, 0.0)) >= ALIGNED_DEG:
            outcome = await self._go_round(cube)  # steps 5 to 8
            if outcome is not None:
                return outcome
        return await self._push(cube)  # step 9

    def _at_fixed_distance(self, cube: CubeEstimate) -> bool:
        return abs(self.sir.pose.distance(cube.x, cube.y) - APPROACH_M) <= APPROACH_TOLERANCE_M

    async def _face(self, x: float, y: float) -> motion.Outcome:
        return await motion.turn(self.d, self.sir, self.sir.pose.bearing_deg(x, y))

    async def _approach(self, cube: CubeEstimate) -> CubeEstimate | None:
        """Steps 1 and 2, in legs of at most APPROACH_LEG_M, each ending with a fresh
        sighting: a cube misread as far away (a row high on its face) is seen again, and
        rightly, from nearer, before the robot drives through it into a wall behind."""
        for _ in range(APPROACH_LEGS):
            if await self._face(cube.x, cube.y) is motion.Outcome.STALLED:
                return None
            gap = min(APPROACH_LEG_M, self.sir.pose.distance(cube.x, cube.y) - APPROACH_M)
            if abs(gap) > 0.04:
                out = await motion.straight(self.d, self.sir, gap, SPEED, obstacle_m=0.08)
                log.debug(
                    "robot %d: approach of %.2f m to the cube seen %.2f m away: %s",
                    self.d.robot_id,
                    gap,
                    cube.distance,
                    out.value,
                )
                if out is not motion.Outcome.DONE:
                    return None
            found = await self._relocate()
            if found is None:
                return None
            cube = found
            if self._at_fixed_distance(cube):
                return cube
        return cube

    async def _relocate(
        self, near: tuple[float, float] | None = None, within: float = RELOCATE_M
    ) -> CubeEstimate | None:
        """A fresh sighting; if the cube is not in view, look 20 degrees to either side.

        With `near`, only a cube seen within `within` of that point is the one looked for:
        another, farther away, is not driven to: a cube lost while pushing taken for one
        a metre off would be driven into a wall (docs/decisions.md, "Cubes near a wall are
        pushed off it along the wall")."""
        for turn in (0.0, -REDETECT_DEG, 2 * REDETECT_DEG):
            if turn:
                await motion.turn(self.d, self.sir, turn)
            found = await self.sir.look()
            if found is not None and (near is None or math.dist(near, (found.x, found.y)) < within):
                return found
        await motion.turn(self.d, self.sir, -REDETECT_DEG)
        return None

    async def _go_round(self, cube: CubeEstimate) -> Result | None:
        """Steps 5 to 8: close in, then circle the cube until lined up with the cluster point."""
        d, sir = self.d, self.sir
        gap = sir.pose.distance(cube.x, cube.y) - ROBOT_LENGTH_M
        if await motion.straight(d, sir, gap, SPEED, obstacle_m=0.06) is motion.Outcome.STALLED:
            return Result.STALLED
        await sir.poll()
        assert sir.psd is not None
        side = 1.0 if sir.psd.left >= sir.psd.right else -1.0  # step 6: the freer side
        for _ in range(2):
            result = await self._circle(cube, side)
            if result is motion.Outcome.DONE:
                return None
            if result is motion.Outcome.STALLED:
                return Result.STALLED
            # Step 8: an obstacle; with the cluster point behind, try the other way round.
            if abs(sir.pose.bearing_deg(0.0, 0.0)) < 90:
                break
            side = -side
        # Not lined up: pushing now would drive the cube away from the cluster point, often
        # into the wall that blocked the way round, where no robot can get behind it again.
        if angle_at_cube_deg(sir.pose, (cube.x, cube.y), (0.0, 0.0)) < ALIGNED_DEG:
            return None
        return Result.OBSTACLE

    async def _circle(self, cube: CubeEstimate, side: float) -> motion.Outcome:
        """Drive round the cube on `side` (+1 left, -1 right) in arcs centred on it."""
        d, sir = self.d, self.sir
        radius = max(ROBOT_LENGTH_M, sir.pose.distance(cube.x, cube.y))
        await self._face(cube.x, cube.y)
        await motion.turn(d, sir, side * 90.0)
        arc = math.radians(ARC_STEP_DEG) * radius
        for _ in range(int(360 / ARC_STEP_DEG)):
            out = await motion.curve(
                d, sir, arc, -side * ARC_STEP_DEG, SPEED, CIRCLE_CLEAR_M, CIRCLE_CLEAR_M
            )
            if out is not motion.Outcome.DONE:
                return out
            if angle_at_cube_deg(sir.pose, (cube.x, cube.y), (0.0, 0.0)) < LINED_UP_DEG:
                await self._face(cube.x, cube.y)
                return motion.Outcome.DONE
        return motion.Outcome.OBSTACLE

    async def _wall_behind(self, cube: CubeEstimate) -> tuple[walls.WallStretch | None, bool]:
        """From a fresh frame: the stretch of wall within `walls.ROOM_M` of the cube, and
        whether another robot is at the cube while a wall is near it (`CROWDED_WALL_M`).

        Raises walls.Corner for a cube in a corner.  Two robots at one cube near a wall,
        neither seeing the other, push it into the wall between them (`clustering.bodies`);
        this robot leaves the cube to the other (docs/decisions.md, "A cube near a wall is
        left to the robot already at it")."""
        pose, image = await self._frame()
        tables = self.sir.tables
        at = (cube.x, cube.y)
        seen = pose.points_to_global(walls.wall_feet_in(image, tables))
        wall = walls.wall_behind(seen, at, walls.ROOM_M)
        others = pose.points_to_global(bodies.robots_seen_in(image, tables))
        if not len(others) or float(np.hypot(*(others - at).T).min()) >= ROBOT_AT_CUBE_M:
            return wall, False
        try:
            near = wall is not None or walls.wall_behind(seen, at, CROWDED_WALL_M) is not None
        except walls.Corner:
            near = True
        return wall, near

    async def _off_the_wall(
        self, cube: CubeEstimate, wall: walls.WallStretch
    ) -> Result | CubeEstimate:
        """Thesis chapter 8: push a cube near a wall off it, in legs along the wall.

        The wall is seen once; after each leg the cube's gap to it comes from a fresh
        sighting and dead reckoning, as the wall near the cube is then often out of view.

        Returns the cube sighted afresh once it has room behind it, for steps 4 to 9 to
        take on; or how the behaviour ended (delivered along the wall to a cluster point
        near it, or failed)."""
        d, sir = self.d, self.sir
        for _ in range(OFF_WALL_LEGS):
            if wall.gap < walls.FLUSH_M:
                return await self._leave(cube, "against a wall")
            plan = walls.plan_along_wall((sir.pose.x, sir.pose.y), (cube.x, cube.y), wall, (0, 0))
            log.debug("robot %d: cube %.3f m off a wall, pushing it off", d.robot_id, wall.gap)
            for x, y in plan.waypoints[:-1]:
                stopped = await self._drive_to(x, y, WAYPOINT_CLEAR_M, cube)
                if stopped is not None:
                    return stopped
            # Sighted afresh from near its start, the cube is placed to a centimetre or
            # two; dead reckoning since the first sighting would put it a few off.
            found = await self._sight_again(cube)
            if found is None:
                return Result.GAVE_UP
            cube, wall = found, dataclasses.replace(wall, gap=wall.gap_of(found.x, found.y))
            if wall.gap < walls.FLUSH_M:
                return await self._leave(cube, "against a wall")
            plan = walls.plan_along_wall((sir.pose.x, sir.pose.y), (cube.x, cube.y), wall, (0, 0))
            stopped = await self._drive_to(*plan.waypoints[-1], None, found)
            if stopped is not None:
                return stopped
            found = await self._sight_again(cube)
            if found is None:
                return Result.GAVE_UP
            if plan.leg is None:
                return await self._push(found)
            await self._face(found.x, found.y)
            if await self._wall_ahead(found, plan.leg):
                return await self._leave(found, "with a wall ahead of the push along the wall")
            reach = sir.pose.distance(found.x, found.y) - CONTACT_M + plan.leg
            if await motion.straight(d, sir, reach, PUSH_SPEED) is motion.Outcome.STALLED:
                return Result.STALLED
            ahead = sir.pose.to_global(CONTACT_M, 0.0)
            await motion.straight(d, sir, -BACK_OFF_M, SPEED)
            sighted = await self._relocate(ahead, LOST_CUBE_M)
            if sighted is None:
                return Result.CUBE_LOST
            cube = sighted
            gap = wall.gap_of(cube.x, cube.y)
            if gap >= walls.CLEAR_OF_WALL_M:
                return cube
            wall = dataclasses.replace(wall, gap=gap)
        return Result.GAVE_UP

    async def _wall_ahead(self, cube: CubeEstimate, leg: float) -> bool:
        """Whether a push of `leg` metres, straight on past the cube in front, would take
        it into a wall in view.  Near a corner a leg along one wall can end in the next
        (docs/decisions.md, "Routes and legs near a wall are looked along first")."""
        pose, image = await self._frame()
        feet = walls.wall_feet_in(image, self.sir.tables)
        heading = math.radians(pose.theta_deg)
        return walls.wall_ahead(
            pose.points_to_global(feet),
            (cube.x, cube.y),
            (math.cos(heading), math.sin(heading)),
            leg,
        )

    async def _frame(self) -> tuple[Pose2, HueImage]:
        """A fresh camera image and the pose it was taken from."""
        frame = await self.d.camera.frame()
        state = await self.d.drive.state()
        image = HueImage.of(frame.image, self.sir.tables, self.d.image_filter)
        return Pose2(state.x, state.y, state.theta_deg), image

    async def _sight_again(self, cube: CubeEstimate) -> CubeEstimate | None:
        """Face where the cube was seen and sight it there afresh."""
        await self._face(cube.x, cube.y)
        return await self._relocate((cube.x, cube.y))

    async def _drive_to(
        self, x: float, y: float, obstacle_m: float | None, cube: CubeEstimate
    ) -> Result | None:
        """Face a point and drive to it, on a way round `cube`; None when there, else why not.

        The PSDs do not see cubes, and the route is planned round one cube only.  So the
        robot looks along the way first: another cube in it is left alone, and so is the
        errand (GAVE_UP), with that cube in view for the Explorer to take on next: a drive
        to a waypoint must not sweep a neighbour into the wall (docs/decisions.md, "Routes
        and legs near a wall are looked along first")."""
        if await self._face(x, y) is motion.Outcome.STALLED:
            return Result.STALLED
        seen = await self.sir.look()
        if (
            seen is not None
            and math.dist((seen.x, seen.y), (cube.x, cube.y)) >= RELOCATE_M
            and walls.in_the_way((self.sir.pose.x, self.sir.pose.y), (x, y), (seen.x, seen.y))
        ):
            log.debug(
                "robot %d: a cube at (%.2f, %.2f) is in the way round the one at (%.2f, %.2f)",
                self.d.robot_id,
                seen.x,
                seen.y,
                cube.x,
                cube.y,
            )
            return Result.GAVE_UP
        out = await motion.straight(
            self.d, self.sir, self.sir.pose.distance(x, y), SPEED, obstacle_m
        )
        if out is motion.Outcome.DONE:
            return None
        return Result.STALLED if out is motion.Outcome.STALLED else Result.OBSTACLE

    async def _leave(self, cube: CubeEstimate, why: str) -> Result:
        """Leave a cube that cannot be pushed anywhere useful, facing away from it."""
        log.debug(
            "robot %d: leaving the cube at (%.2f, %.2f), %s", self.d.robot_id, cube.x, cube.y, why
        )
        await self._turn_away()
        return Result.GAVE_UP

    async def _turn_away(self) -> None:
        await motion.turn(
            self.d,
            self.sir,
            float(self.rng.choice([-1.0, 1.0])) * float(self.rng.uniform(120, 180)),
        )

    async def _push(self, cube: CubeEstimate) -> Result:
        d, sir = self.d, self.sir
        if await self._face(cube.x, cube.y) is motion.Outcome.STALLED:
            return Result.STALLED
        contact = sir.pose.distance(cube.x, cube.y) - CONTACT_M
        await motion.straight(d, sir, contact, SPEED)
        redetects = 0
        lost = 0
        give_up_at = d.timer.now() + PUSH_TIMEOUT_S
        while d.timer.now() < give_up_at:
            pose = sir.pose
            steer = max(-MAX_STEER_DEG, min(MAX_STEER_DEG, STEER_GAIN * pose.bearing_deg(0.0, 0.0)))
            await d.drive.set_speed(PUSH_SPEED, steer)
            await sir.fresh()
            assert sir.psd is not None
            in_the_way = self._robot_in_the_way()
            if in_the_way is not None and not await self._give_way(*in_the_way):
                return Result.OBSTACLE
            to_cluster = sir.pose.distance(0.0, 0.0)
            if to_cluster < ARRIVE_M:
                log.debug(
                    "robot %d: delivered at %.2f m from the cluster point", d.robot_id, to_cluster
                )
                return await self._delivered()
            if sir.stalled:
                await d.drive.stop()
                if to_cluster < CLUSTER_BLOCKS_M:
                    log.debug("robot %d: blocked by the cluster at %.2f m", d.robot_id, to_cluster)
                    return await self._delivered()
                return Result.STALLED
            holding = sir.psd.front < POSSESSION_PSD_M or (
                sir.cube is not None and sir.cube.distance < POSSESSION_SIGHT_M
            )
            lost = 0 if holding else lost + 1
            if lost >= LOST_CHECKS:
                log.debug(
                    "robot %d: cube lost at %.2f m from the cluster point", d.robot_id, to_cluster
                )
                await d.drive.stop()
                redetects += 1
                if redetects > 2:
                    return Result.CUBE_LOST
                ahead = sir.pose.to_global(CONTACT_M, 0.0)
                await motion.straight(d, sir, -0.10, SPEED)
                found = await self._relocate(ahead, LOST_CUBE_M)
                if found is None:
                    return Result.CUBE_LOST
                await self._face(found.x, found.y)
                await motion.straight(
                    d, sir, sir.pose.distance(found.x, found.y) - CONTACT_M, SPEED
                )
                lost = 0
        await d.drive.stop()
        log.debug("robot %d: no progress pushing for %.0f s", d.robot_id, PUSH_TIMEOUT_S)
        return Result.GAVE_UP

    def _robot_in_the_way(self) -> tuple[float, float] | None:
        """Where (ahead, left) the latest frame shows a robot in the path of the push, if
        it does (thesis 5.3).

        The PSDs cannot help: the front one reads the pushed cube, and the side ones look
        40 degrees off the path.  A Pusher that drove on would shove the robot in its way,
        and whatever that robot is shoved into (docs/decisions.md, "A Pusher stops for a
        robot in the way of its push")."""
        for x, y in self.sir.robots:
            ahead, left = self.sir.pose.to_local(float(x), float(y))
            if 0.0 < ahead < PATH_AHEAD_M and abs(left) < PATH_HALF_M:
                return ahead, left
        return None

    async def _give_way(self, ahead: float, left: float) -> bool:
        """Stand while a robot is in the way; True once it has moved off, False after
        GIVE_WAY_S, when the cube is left where it is for the robot to avoid."""
        d, sir = self.d, self.sir
        await d.drive.stop()
        log.debug(
            "robot %d: a robot %.2f m ahead and %.2f m left is in the way of the push, "
            "%.2f m from the cluster point, at t=%.1f",
            d.robot_id,
            ahead,
            left,
            sir.pose.distance(0.0, 0.0),
            d.timer.now(),
        )
        until = d.timer.now() + GIVE_WAY_S
        while d.timer.now() < until:
            await sir.fresh()
            if self._robot_in_the_way() is None:
                return True
        log.debug("robot %d: the robot in the way stayed, leaving the cube", d.robot_id)
        return False

    async def _delivered(self) -> Result:
        """Back off to the fixed distance, re-estimate the cluster and nudge its position.

        The own cluster is measured as any other spot is in step 3: from APPROACH_M off its
        nearest cube.  Measured from wherever the push ended (often inside the cluster's
        rim, its cubes filling the view), it would read denser than any cluster the robot
        meets later, and robots would keep rival clusters for ever (6.2.2: the estimate
        depends strongly on the distance)."""
        d, sir = self.d, self.sir
        await d.drive.stop()
        self.status.cubes_pushed += 1
        await motion.straight(d, sir, -BACK_OFF_M, SPEED)
        await self._face(0.0, 0.0)
        nearest = await self._relocate()
        if nearest is not None:
            nearest = await self._approach(nearest)
        scan = await scan_density(d, sir)
        fixed = nearest is not None and self._at_fixed_distance(nearest)
        log.debug(
            "robot %d: own cluster read %.3f%s",
            d.robot_id,
            scan.density,
            "" if fixed else ", not from the fixed distance: not counted",
        )
        moved = (0.0, 0.0)
        if scan.density > 0:
            if fixed:
                self.cluster.remeasured(scan.density)
                self.status.density = self.cluster.density
            if scan.centre is not None and math.hypot(*scan.centre) < 0.3:
                self.cluster.measured(scan.spread)
                moved = await self.cluster.shift(d, sir, *scan.centre)
        await self.cluster.keep_off_walls(d, sir, scan.walls - moved)
        await self._turn_away()
        return Result.DONE
