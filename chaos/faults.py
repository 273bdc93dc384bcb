"""One class per fault kind: inject it, time its detection and its recovery.

Detection is when the rest of the system noticed (the world marking a body inert or a
straggler, the world's token vanishing for every robot), recovery when it is whole
again (the lockstep advancing without the dead robot, the robot rejoining, every robot
reclaiming its body in a resumed world).  Times are wall seconds after the injection;
every wait is on an observed condition, bounded by `Context.timeout_s`.
"""

from __future__ import annotations

import abc
import asyncio
import signal
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from chaos import schedule
from chaos.errors import ChaosError
from chaos.observe import Event, Observer
from chaos.schedule import FaultSpec
from chaos.swarm import WORLD, Swarm, robot_name
from world.protocol import dumps

BACK = ("straggler_rejoined", "robot_reclaimed", "robot_revived")
"""Events that say a robot that was cut off (hung, partitioned) takes part again."""
NOTICED = ("straggler", "robot_dead")
MOVED_M, TURNED_RAD = 0.02, 0.2
"""A new robot takes part once its body has moved 2 cm or turned 0.2 rad."""


@dataclass
class Context:
    swarm: Swarm
    observer: Observer
    rng: np.random.Generator
    timeout_s: float = 60.0
    """Wall seconds to wait for a detection or a recovery before calling it missed."""
    radio_loss: float = 0.0
    """The robots' configured loss, restored after a burst."""
    remove_dead: bool = False
    """The world takes dead bodies out (`--remove-dead`): a kill settles once it has."""


@dataclass
class Record:
    kind: str
    at: float
    target: int | None = None
    injected_sim: float | None = None
    injected_wall: float | None = None
    detected_after_s: float | None = None
    recovered_after_s: float | None = None
    detail: dict[str, Any] = field(default_factory=dict)
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None and self.recovered_after_s is not None

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "at": self.at,
            "target": self.target,
            "injected_sim": self.injected_sim,
            "detected_after_s": self.detected_after_s,
            "recovered_after_s": self.recovered_after_s,
            "ok": self.ok,
            "detail": self.detail,
            "error": self.error,
        }


class Fault(abc.ABC):
    kind: ClassVar[str]
    needs_robot: ClassVar[bool] = True

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.record = Record(spec.kind, spec.at)
        self.settled = asyncio.Event()
        """Set once the injection has taken effect as far as it can with the clock held
        (chaos/harness.py holds a lockstep clock until then, so runs repeat)."""

    def _since(self, wall: float | None) -> float | None:
        assert self.record.injected_wall is not None
        return None if wall is None else round(max(0.0, wall - self.record.injected_wall), 4)

    def _target(self, ctx: Context) -> int:
        live = ctx.swarm.live_robots()
        if self.spec.robot is not None:
            if self.spec.robot not in live:
                raise ChaosError(f"robot {self.spec.robot} is not running or is under a fault")
            return self.spec.robot
        if not live:
            raise ChaosError("no robot is free to take this fault")
        return int(ctx.rng.choice(live))

    async def run(self, ctx: Context) -> Record:
        """The whole life of the fault; any failure is recorded, never raised."""
        rec = self.record
        target: int | None = None
        try:
            if self.needs_robot:
                target = rec.target = self._target(ctx)
                ctx.swarm.busy.add(target)
            rec.injected_sim = ctx.observer.sim_t
            rec.injected_wall = time.time()
            await self.play(ctx)
            self.settled.set()
            if rec.detected_after_s is None and "no_detection" not in rec.detail:
                rec.error = f"not detected within {ctx.timeout_s:.0f} s"
            elif rec.recovered_after_s is None and rec.error is None:
                rec.error = f"not recovered within {ctx.timeout_s:.0f} s"
        except ChaosError as exc:
            rec.error = str(exc)
        finally:
            self.settled.set()
            if target is not None:
                ctx.swarm.busy.discard(target)
        return rec

    @abc.abstractmethod
    async def play(self, ctx: Context) -> None:
        """Inject the fault and wait for its detection and recovery (one per fault kind)."""

    async def _noticed(self, ctx: Context, rid: int, since: float) -> Event | None:
        """Wait, while the fault lasts, for the world to skip or bury the robot."""
        obs = ctx.observer
        ev = await obs.wait(lambda: obs.event(NOTICED, rid, since), max(self.spec.duration, 0.01))
        if ev is not None:
            self.record.detected_after_s = self._since(ev.wall)
            self.record.detail["noticed_as"] = ev.name
        return ev

    async def _rejoined(self, ctx: Context, rid: int, since: float) -> None:
        """Recovered when the world counts the robot in again after `since`."""
        obs = ctx.observer
        back = await obs.wait(lambda: obs.event(BACK, rid, since), ctx.timeout_s)
        if back is not None:
            self.record.detail["rejoined_as"] = back.name
            self.record.recovered_after_s = self._since(back.wall)


class KillRobot(Fault):
    """kill -9 of a robot process: detected when its body goes inert, recovered when the
    lockstep clock has advanced past the death without it."""

    kind = schedule.KILL_ROBOT

    async def play(self, ctx: Context) -> None:
        rid, obs = self.record.target, ctx.observer
        assert rid is not None and self.record.injected_wall is not None
        await ctx.swarm.kill(robot_name(rid))
        dead = await obs.wait(
            lambda: obs.event(("robot_dead",), rid, self.record.injected_wall or 0), ctx.timeout_s
        )
        if dead is None:
            return
        self.record.detected_after_s = self._since(dead.wall)
        self.record.detail["body_inert_at_sim"] = dead.t
        if ctx.remove_dead:
            removed = await obs.wait(
                lambda: obs.event(("robot_removed",), rid, dead.wall), ctx.timeout_s
            )
            if removed is not None:
                self.record.detail["body_removed_after_s"] = self._since(removed.wall)
        self.settled.set()
        on = await obs.wait(lambda: obs.sim_t > dead.t + 0.5 and obs.metrics_wall, ctx.timeout_s)
        self.record.recovered_after_s = self._since(on)


class AddRobot(Fault):
    """A new robot process mid-run: detected when the world gives it a body (the join
    time), recovered when that body has moved (it takes part)."""

    kind = schedule.ADD_ROBOT
    needs_robot = False

    async def play(self, ctx: Context) -> None:
        rid = self.spec.robot if self.spec.robot is not None else ctx.swarm.next_id()
        if rid in ctx.swarm.started:
            raise ChaosError(f"robot {rid} was already started in this run")
        self.record.target = rid
        obs, since = ctx.observer, self.record.injected_wall or 0.0
        await ctx.swarm.start_robot(rid)
        joined = await obs.wait(lambda: obs.event(("robot_joined",), rid, since), ctx.timeout_s)
        if joined is None:
            return
        self.record.detected_after_s = self._since(joined.wall)
        self.settled.set()
        start = await obs.wait(lambda: obs.body(rid), ctx.timeout_s)
        if start is None:
            return
        p0 = list(start["pose"])

        def moved() -> float | None:
            body = obs.body(rid)
            if body is None:
                return None
            p = body["pose"]
            far = abs(p[0] - p0[0]) + abs(p[1] - p0[1]) >= MOVED_M
            return time.time() if far or abs(p[2] - p0[2]) >= TURNED_RAD else None

        self.record.recovered_after_s = self._since(await obs.wait(moved, ctx.timeout_s))


class HangRobot(Fault):
    """SIGSTOP for `duration` wall seconds, then SIGCONT: detected when the world skips the
    robot as a straggler (or, past the lease, marks it dead), recovered when it rejoins."""

    kind = schedule.HANG_ROBOT

    async def play(self, ctx: Context) -> None:
        rid, obs, swarm = self.record.target, ctx.observer, ctx.swarm
        assert rid is not None and self.record.injected_wall is not None
        since = self.record.injected_wall
        noticed = None
        swarm.signal(robot_name(rid), signal.SIGSTOP)
        self.settled.set()  # a straggler is noticed only as the clock runs
        try:
            noticed = await self._noticed(ctx, rid, since)
            if noticed is not None:
                t_noticed = obs.sim_t
                await obs.wait(lambda: time.time() >= since + self.spec.duration, ctx.timeout_s)
                self.record.detail["sim_s_advanced_while_hung"] = round(obs.sim_t - t_noticed, 3)
            else:
                self.record.detail["no_detection"] = (
                    f"the hang of {self.spec.duration} s was shorter than the straggler timeout"
                )
        finally:
            swarm.signal(robot_name(rid), signal.SIGCONT)
        resumed = time.time()
        self.record.detail["sigcont_after_s"] = self._since(resumed)
        if noticed is None:
            self.record.recovered_after_s = self._since(resumed)
            return
        await self._rejoined(ctx, rid, resumed)


class KillWorld(Fault):
    """kill -9 of the world, restart with --resume after `duration` wall seconds: detected
    when the world's token goes (robots pause on it), recovered when every robot that was
    running has reclaimed its body in the resumed world and its clock advances."""

    kind = schedule.KILL_WORLD
    needs_robot = False

    async def play(self, ctx: Context) -> None:
        obs, swarm, rec = ctx.observer, ctx.swarm, self.record
        since = rec.injected_wall or 0.0
        robots = swarm.live_robots()
        t_kill = obs.sim_t
        await swarm.kill(WORLD)
        gone = await obs.wait(lambda: obs.world_gone_since(since), ctx.timeout_s)
        rec.detected_after_s = self._since(gone)
        await obs.wait(lambda: time.time() >= since + self.spec.duration, ctx.timeout_s)
        if not swarm.checkpoint.exists():
            raise ChaosError(f"no checkpoint at {swarm.checkpoint} to resume from")
        restart = time.time()
        rec.detail["restarted_after_s"] = self._since(restart)
        await swarm.start_world(resume=True)
        started = await obs.wait(
            lambda: obs.event(("world_started",), None, restart), ctx.timeout_s
        )
        if started is None:
            return
        t_resumed = started.t
        rec.detail["sim_s_lost"] = round(t_kill - t_resumed, 3)

        def all_back() -> float | None:
            back = [obs.event(("robot_reclaimed", "robot_joined"), r, restart) for r in robots]
            still = [r for r, ev in zip(robots, back, strict=True) if ev is None]
            if any(swarm.running(robot_name(r)) for r in still):
                return None
            return max((ev.wall for ev in back if ev is not None), default=time.time())

        # The resumed world starts paused: the harness lets its clock go once every robot
        # is back, so no robot misses ticks that the others take part in.
        back = await obs.wait(all_back, ctx.timeout_s)
        self.settled.set()
        if back is None or not await obs.wait(lambda: obs.sim_t > t_resumed, ctx.timeout_s):
            return
        rec.detail["robots_reclaimed"] = len(robots)
        rec.recovered_after_s = self._since(back)


class RadioLoss(Fault):
    """A burst of radio loss: the robots' channel model drops `loss` of what they receive
    for `duration` wall seconds (a `ctl` op with the admin token).  Detected when the
    robots report the new loss, recovered when they report it restored."""

    kind = schedule.RADIO_LOSS
    needs_robot = False

    async def play(self, ctx: Context) -> None:
        swarm, rec = ctx.swarm, self.record
        targets = [self.spec.robot] if self.spec.robot is not None else swarm.live_robots()
        if not targets:
            raise ChaosError("no robot is running to take a radio loss burst")
        rec.detail["robots"] = targets
        since = rec.injected_wall or 0.0
        set_at = await self._set(ctx, targets, self.spec.loss)
        rec.detected_after_s = self._since(set_at)
        await ctx.observer.wait(lambda: time.time() >= since + self.spec.duration, ctx.timeout_s)
        restored = await self._set(ctx, targets, ctx.radio_loss)
        rec.recovered_after_s = self._since(restored)

    async def _set(self, ctx: Context, targets: list[int], loss: float) -> float | None:
        """Tell each robot; the wall time when the last of them logged that it applied it."""
        launcher = ctx.swarm.launcher
        marks = {r: launcher.mark(robot_name(r)) for r in targets}
        needle = f"radio loss now {loss:.3f}"
        for rid in targets:
            msg = {"op": "radio_loss", "loss": loss}
            ctx.observer.session.put(ctx.swarm.keys.ctl(rid), dumps(msg))
        self.settled.set()

        def applied() -> bool:
            return all(
                not ctx.swarm.running(robot_name(r))
                or any(needle in line for line in launcher.since(robot_name(r), marks[r]))
                for r in targets
            )

        ok = await ctx.observer.wait(applied, ctx.timeout_s)
        return time.time() if ok else None


class Partition(Fault):
    """A robot host's only link down for `duration` wall seconds, then up again: detected
    when the world skips or buries the cut-off robot, recovered when it rejoins."""

    kind = schedule.PARTITION

    async def play(self, ctx: Context) -> None:
        rid, obs, swarm = self.record.target, ctx.observer, ctx.swarm
        assert rid is not None and self.record.injected_wall is not None
        if swarm.topology is None:
            raise ChaosError("a partition needs hosts in network namespaces (--netns)")
        since = self.record.injected_wall
        await swarm.set_link(rid, up=False)
        self.settled.set()
        try:
            if await self._noticed(ctx, rid, since) is not None:
                dead = await obs.wait(
                    lambda: obs.event(("robot_dead",), rid, since),
                    max(0.01, since + self.spec.duration - time.time()),
                )
                if dead is not None:
                    self.record.detail["inert_after_s"] = self._since(dead.wall)
            await obs.wait(lambda: time.time() >= since + self.spec.duration, ctx.timeout_s)
        finally:
            await swarm.set_link(rid, up=True)
        healed = time.time()
        self.record.detail["healed_after_s"] = self._since(healed)
        await self._rejoined(ctx, rid, healed)


FAULTS: dict[str, type[Fault]] = {
    cls.kind: cls for cls in (KillRobot, AddRobot, HangRobot, KillWorld, RadioLoss, Partition)
}


def make(spec: FaultSpec) -> Fault:
    return FAULTS[spec.kind](spec)
