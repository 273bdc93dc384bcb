"""A chaos run: start a swarm as swarm-demo does, fire the scheduled faults, check the
invariants and build the report.  `swarm-chaos` (chaos/cli.py) and the tests call `run`."""

from __future__ import annotations

import asyncio
import logging
import sys
import tempfile
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from chaos import faults, report
from chaos.errors import ChaosError
from chaos.faults import Context, Fault
from chaos.invariants import Invariants
from chaos.netns import Topology
from chaos.observe import Observer
from chaos.schedule import FaultSpec
from chaos.swarm import WORLD, ChaosLauncher, Swarm
from robotics.runtime import connect
from world.net import NetOptions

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
    swarm = Swarm(launcher, world_args, scenario_args, _robot_args(cfg), tmp / "checkpoint.json")
    swarm.topology = topology
    invariants = Invariants(lambda: swarm.dead)
    started_wall = time.monotonic()
    session: zenoh.Session | None = None
    observer: Observer | None = None
    records: list[Fault] = []
    errors: list[str] = []
    try:
        await swarm.start_router()
        await swarm.router_listening(START_TIMEOUT_S)
        session = await connect(
            NetOptions(connect=(swarm.router_endpoint,), mode="client"), START_TIMEOUT_S
        )
        observer = Observer(session, swarm.keys, invariants.feed, invariants.world_restarted)
        observer.declare()
        await swarm.start_world()
        obs = observer
        if not await obs.wait(obs.world_up, START_TIMEOUT_S):
            raise ChaosError(f"the world did not come up within {START_TIMEOUT_S:.0f} s")
        for rid in range(1, cfg.robots + 1):
            await swarm.start_robot(rid)
        joined = await obs.wait(
            lambda: all(obs.event(("robot_joined",), r, 0) for r in swarm.started),
            START_TIMEOUT_S,
        )
        if not joined:
            raise ChaosError(f"not every robot joined within {START_TIMEOUT_S:.0f} s")
        ctx = Context(
            swarm, obs, np.random.default_rng(cfg.seed), cfg.fault_timeout, cfg.radio_loss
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
    """Fire each fault when the world's clock reaches it; end on `cfg.until` or a timeout."""
    obs, swarm = ctx.observer, ctx.swarm
    pending = sorted(cfg.faults, key=lambda f: f.at)
    fired: list[tuple[Fault, asyncio.Task[Any]]] = []
    last_done_t = 0.0
    try:
        while True:
            await obs.next_change(1.0)
            t = obs.sim_t
            while pending and pending[0].at <= t:
                fault = faults.make(pending.pop(0))
                fired.append((fault, asyncio.create_task(fault.run(ctx), name=fault.spec.kind)))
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


def _progress(obs: Observer, wall: float) -> None:
    m = obs.metrics
    if not m:
        return
    sys.stderr.write(
        f"\rt={m['t']:7.1f}s sim  wall {wall:6.1f}s  clusters {m.get('clusters', 0):3d}  "
        f"largest {m.get('largest', 0):3d}/{m.get('cubes', 0):<3d}  robots {m.get('robots_alive', 0)}"
    )
    sys.stderr.flush()
