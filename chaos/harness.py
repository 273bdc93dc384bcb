"""A chaos run: start a swarm as swarm-demo does, fire the scheduled faults, check the
invariants and build the report.  `swarm-chaos` (chaos/cli.py) and the tests call `run`."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import sys
import tempfile
import time
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from chaos import faults, report, schedule
from chaos.errors import ChaosError
from chaos.faults import Context, Fault
from chaos.invariants import Invariants
from chaos.netns import Topology
from chaos.observe import Event, Observer
from chaos.schedule import FaultSpec
from chaos.swarm import WORLD, ChaosLauncher, Swarm
from robotics.ctl import admin_patiently
from robotics.runtime import connect
from world.security import OPERATOR

log = logging.getLogger("swarm.chaos")
START_TIMEOUT_S = 60.0
UNTIL = ("clustered", "faults")


@dataclass
class ChaosConfig:
    """What to run and which faults to inject (the flags of swarm-chaos)."""

    faults: list[FaultSpec] = field(default_factory=list)
    robots: int = 2
    scenario: str | None = None
    arena: tuple[float, float] = (2.0, 2.0)
    cubes: int = 30
    seed: int = 1
    clock: str = "lockstep"
    speed: float = 1.0
    strategy: str = "implicit"
    no_noise: bool = False
    remove_dead: bool = False
    """A killed robot's body leaves the arena (a robot taken out, thesis 3) instead of
    staying as an inert obstacle (a robot broken down where it stood)."""
    radio_loss: float = 0.0
    straggler_timeout: float = 1.0
    checkpoint_every: float = 5.0
    netns: bool = False
    until: str = "clustered"
    tail_sim: float = 5.0
    timeout_sim: float = 3600.0
    timeout_wall: float = 3600.0
    fault_timeout: float = 60.0
    quiet: bool = True
    progress: bool = False
    workdir: str | None = None

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["faults"] = [f.to_json() for f in self.faults]
        return data


def _world_args(cfg: ChaosConfig) -> tuple[list[str], list[str]]:
    always = [
        "--clock",
        cfg.clock,
        "--speed",
        str(cfg.speed),
        "--straggler-timeout",
        str(cfg.straggler_timeout),
        "--checkpoint-every",
        str(cfg.checkpoint_every),
        "--log-level",
        "WARNING",
        *(["--no-noise"] if cfg.no_noise else []),
        *(["--remove-dead"] if cfg.remove_dead else []),
        "--paused",  # robots join a held clock, one at a time, as in swarm-demo
    ]
    if cfg.scenario:
        return always, ["--scenario", cfg.scenario]
    w, h = cfg.arena
    return always, ["--arena", f"{w}x{h}", "--cubes", str(cfg.cubes), "--seed", str(cfg.seed)]


def _robot_args(cfg: ChaosConfig) -> list[str]:
    return [
        "--strategy",
        cfg.strategy,
        "--autostart",
        "--seed",
        str(cfg.seed),
        "--radio-loss",
        str(cfg.radio_loss),
        "--connect-timeout",
        str(START_TIMEOUT_S),
        "--log-level",
        "WARNING",
    ]


async def run(cfg: ChaosConfig) -> dict[str, Any]:
    """Run one chaos scenario to its end and return the report (see chaos/report.py)."""
    with tempfile.TemporaryDirectory(prefix="swarm-chaos-", dir=cfg.workdir) as tmp:
        topology = None
        if cfg.netns:
            topology = await asyncio.to_thread(Topology().create)
        try:
            return await _run(cfg, Path(tmp), topology)
        finally:
            if topology is not None:
                await asyncio.to_thread(topology.close)


async def _run(cfg: ChaosConfig, tmp: Path, topology: Topology | None) -> dict[str, Any]:
    launcher = ChaosLauncher(world_name=f"chaos-{uuid.uuid4().hex[:8]}", echo=not cfg.quiet)
    world_args, scenario_args = _world_args(cfg)
    swarm = Swarm(
        launcher, world_args, scenario_args, _robot_args(cfg), tmp / "checkpoint.json", topology
    )
    invariants = Invariants(lambda: swarm.dead)
    started_wall = time.monotonic()
    session: zenoh.Session | None = None
    observer: Observer | None = None
    records: list[Fault] = []
    errors: list[str] = []
    try:
        await swarm.start_router()
        await swarm.router_listening(START_TIMEOUT_S)
        session = await connect(launcher.net_options(OPERATOR), START_TIMEOUT_S)
        observer = Observer(session, swarm.keys, invariants.feed, invariants.world_restarted)
        observer.declare()
        await swarm.start_world()
        obs = observer
        if not await obs.wait(obs.world_up, START_TIMEOUT_S):
            raise ChaosError(f"the world did not come up within {START_TIMEOUT_S:.0f} s")
        for rid in range(1, cfg.robots + 1):
            # One at a time: bodies enter the physics in id order, so a run repeats.
            await swarm.start_robot(rid)
            if not await obs.wait(_joined(obs, rid), START_TIMEOUT_S):
                raise ChaosError(f"robot {rid} did not join within {START_TIMEOUT_S:.0f} s")
        ctx = Context(
            swarm,
            obs,
            np.random.default_rng(cfg.seed),
            cfg.fault_timeout,
            cfg.radio_loss,
            cfg.remove_dead,
        )
        records = await _play(cfg, ctx, started_wall, errors)
    except ChaosError as exc:
        errors.append(str(exc))
    finally:
        if observer is not None:  # the report is of the run, not of its teardown
            observer.close()
        await swarm.shutdown()
        if session is not None:
            session.close()
    assert observer is not None or errors
    return report.build(
        cfg.to_json(),
        [f.record for f in records],
        invariants,
        observer,
        swarm,
        time.monotonic() - started_wall,
        errors,
    )


async def _play(
    cfg: ChaosConfig, ctx: Context, started_wall: float, errors: list[str]
) -> list[Fault]:
    """Fire each fault when the world's clock reaches it; end on `cfg.until` or a timeout.

    In lockstep the world's clock is held at each fault's time (`pause_at`) until the
    fault has settled (a killed robot's body inert, or gone; a new robot registered), so a
    seeded run with faults repeats like one without (docs/decisions.md)."""
    obs, swarm = ctx.observer, ctx.swarm
    pending = sorted(cfg.faults, key=lambda f: f.at)
    fired: list[tuple[Fault, asyncio.Task[Any]]] = []
    last_done_t = 0.0
    holds = cfg.clock == "lockstep"
    go_on_wall = time.time()
    await _go_on(ctx, pending[0].at if holds and pending else None)
    try:
        while True:
            await obs.next_change(1.0)
            t = obs.sim_t
            if holds and pending:
                paused = obs.paused_at(go_on_wall)
                t = paused.t if paused is not None else min(t, pending[0].at - 1e-6)
            batch: list[Fault] = []
            if holds and pending and pending[0].at <= t + 1e-9:
                await _at_rest(ctx, cfg.fault_timeout)
            while pending and pending[0].at <= t + 1e-9:
                fault = faults.make(pending.pop(0))
                fired.append((fault, asyncio.create_task(fault.run(ctx), name=fault.spec.kind)))
                batch.append(fault)
            if batch and (holds or any(f.kind == schedule.KILL_WORLD for f in batch)):
                await _settle(batch, cfg.fault_timeout)
                go_on_wall = time.time()
                await _go_on(ctx, pending[0].at if holds and pending else None)
            if cfg.progress:
                _progress(obs, time.monotonic() - started_wall)
            active = [f for f, task in fired if not task.done()]
            finished = not pending and not active
            last_done_t = (last_done_t or t) if finished else 0.0
            if finished and cfg.until == "clustered" and obs.clustered_at is not None:
                break
            if finished and cfg.until == "faults" and t >= last_done_t + cfg.tail_sim:
                break
            if t >= cfg.timeout_sim:
                break
            if time.monotonic() - started_wall > cfg.timeout_wall:
                errors.append(f"wall-time limit of {cfg.timeout_wall:.0f} s reached")
                break
            world_fault = any(f.kind == "kill_world" for f in active)
            if not swarm.running(WORLD) and not world_fault:
                errors.append("the world process ended by itself")
                break
    finally:
        for fault, task in fired:
            if not task.done():
                task.cancel()
                fault.record.error = fault.record.error or "the run ended before it recovered"
        await asyncio.gather(*(task for _, task in fired), return_exceptions=True)
        if cfg.progress:
            sys.stderr.write("\n")
    for kind in sorted({f.kind for f in pending}):
        errors.append(f"{kind} fault(s) never fired: the run ended first")
    return [f for f, _ in fired]


def _joined(obs: Observer, rid: int) -> Callable[[], Event | None]:
    return lambda: obs.event(("robot_joined",), rid, 0)


async def _settle(batch: list[Fault], timeout: float) -> None:
    """Until every fault of `batch` has taken effect (bounded: a fault that never settles
    is recorded as such by its own task, and the run goes on)."""
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(timeout):
            for fault in batch:
                await fault.settled.wait()


async def _at_rest(ctx: Context, timeout: float) -> None:
    """Until every robot has acked the paused tick: none is mid-way through a request a
    fault could cut, whichever way the processes happen to be scheduled."""
    swarm, session = ctx.swarm, ctx.observer.session
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            status = await admin_patiently(session, swarm.keys, "status", {}, timeout)
        except RuntimeError as exc:
            raise ChaosError(str(exc)) from exc
        if status.get("quiescent"):
            return
        await asyncio.sleep(0.05)
    log.warning("robots still busy %.0f s after the clock was held; injecting anyway", timeout)


async def _go_on(ctx: Context, hold_at: float | None) -> None:
    """Let the (paused) world's clock go on, to be held again at `hold_at` if given."""
    swarm, session = ctx.swarm, ctx.observer.session
    try:
        if hold_at is not None:
            await admin_patiently(session, swarm.keys, "pause_at", {"t": hold_at}, 60.0)
        await admin_patiently(session, swarm.keys, "resume", {}, 60.0)
    except RuntimeError as exc:
        raise ChaosError(str(exc)) from exc


def _progress(obs: Observer, wall: float) -> None:
    m = obs.metrics
    if not m:
        return
    sys.stderr.write(
        f"\rt={m['t']:7.1f}s sim  wall {wall:6.1f}s  clusters {m.get('clusters', 0):3d}  "
        f"largest {m.get('largest', 0):3d}/{m.get('cubes', 0):<3d}  robots {m.get('robots_alive', 0)}"
    )
    sys.stderr.flush()
