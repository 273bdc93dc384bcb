"""The processes of a chaos run: router, world and robots, on one host or on several.

Built on `robotics.launcher.Launcher` (spawn, signals, teardown, children that end with
their launcher).  On one host everything listens on loopback; with a `Topology` the
router and the world run in the hub namespace and each robot in a host namespace of its
own, robots connecting to the router's TCP endpoint and listening on their host's
address, so that peers can link to them directly.
"""

from __future__ import annotations

import asyncio
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from chaos.errors import ChaosError
from chaos.netns import Topology
from robotics.launcher import Launcher, free_port
from world.protocol import Keys
from world.security import robot_user

ROUTER, WORLD = "router", "world"
LOG_TAIL = 40


@dataclass
class ChaosLauncher(Launcher):
    """A Launcher that keeps the last lines of every child, for the report and for waits."""

    tails: dict[str, deque[str]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    _line: asyncio.Event = field(default_factory=asyncio.Event)

    async def _pump(self, name: str, proc: asyncio.subprocess.Process) -> None:
        assert proc.stdout is not None
        tail = self.tails.setdefault(name, deque(maxlen=LOG_TAIL))
        async for raw in proc.stdout:
            text = raw.decode(errors="replace").rstrip("\n")
            tail.append(text)
            self.counts[name] = self.counts.get(name, 0) + 1
            self._line.set()
            if self.echo:
                sys.stdout.write(f"[{name}] {text}\n")
                sys.stdout.flush()

    def mark(self, name: str) -> int:
        """How many lines `name` has printed so far: pass it to `since`."""
        return self.counts.get(name, 0)

    def since(self, name: str, mark: int) -> list[str]:
        """The lines `name` printed after `mark` (at most the last LOG_TAIL)."""
        new = self.counts.get(name, 0) - mark
        return list(self.tails.get(name, ()))[-new:] if new > 0 else []

    async def wait_line(self, name: str, needle: str, mark: int, timeout: float) -> str:
        """The first line of `name` after `mark` that contains `needle`; TimeoutError."""
        async with asyncio.timeout(timeout):
            while True:
                found = [line for line in self.since(name, mark) if needle in line]
                if found:
                    return found[0]
                self._line.clear()
                await self._line.wait()


def robot_name(rid: int) -> str:
    return f"robot {rid}"


@dataclass
class Swarm:
    """Starts and signals the run's processes and remembers which robots are dead."""

    launcher: ChaosLauncher
    world_args: list[str]
    """Flags of every world start (clock, checkpoints, noise)."""
    scenario_args: list[str]
    """Flags of the first start only: a resumed world takes its arena from the checkpoint."""
    robot_args: list[str]
    checkpoint: Path
    topology: Topology | None = None
    router_port: int = field(default_factory=free_port)
    dead: dict[int, float] = field(default_factory=dict)
    """Robot id -> wall time of its kill -9 (the invariants read it)."""
    busy: set[int] = field(default_factory=set)
    """Robots under a fault right now: not picked as the target of another one."""
    started: list[int] = field(default_factory=list)

    @property
    def keys(self) -> Keys:
        return Keys(self.launcher.world_name)

    def __post_init__(self) -> None:
        # The launcher issues its credentials for the router's address.
        self.launcher.port = self.router_port
        self.launcher.host = self.topology.hub_ip if self.topology else "127.0.0.1"

    @property
    def router_endpoint(self) -> str:
        return self.launcher.endpoint

    def net_flags(self, user: str) -> list[str]:
        """How a child joins as `user`: with its credentials, or as a plain client."""
        return self.launcher.net_flags(user)

    @property
    def observer_listen(self) -> str:
        return f"tcp/{self.topology.observer_ip if self.topology else '127.0.0.1'}:0"

    def _hub(self) -> list[str]:
        return self.topology.exec_prefix(None) if self.topology else []

    async def start_router(self) -> None:
        await self.launcher.spawn(
            ROUTER,
            "world.router",
            [*self.launcher.router_flags(), "--log-level", "WARNING"],
            self._hub(),
        )

    async def router_listening(self, timeout: float) -> None:
        """Until the router's socket is bound (ChaosError after `timeout`)."""
        try:
            await self.launcher.router_up(self.launcher.children[ROUTER], timeout)
        except RuntimeError as exc:
            raise ChaosError(f"the router at {self.router_endpoint} is not up: {exc}") from None

    async def start_world(self, resume: bool = False) -> None:
        source = ["--resume", str(self.checkpoint)] if resume else self.scenario_args
        args = [
            "--world",
            self.launcher.world_name,
            *self.launcher.world_flags(),
            "--checkpoint",
            str(self.checkpoint),
            *self.world_args,
            *source,
        ]
        await self.launcher.spawn(WORLD, "world.cli", args, self._hub())

    async def start_robot(self, rid: int) -> None:
        prefix: list[str] = []
        if self.topology is not None:
            await asyncio.to_thread(self.topology.add_host, rid)
            prefix = self.topology.exec_prefix(rid)
        args = [  # a client of the router, which routes its radio (docs/protocol.md, "Network")
            "--id",
            str(rid),
            "--world",
            self.launcher.world_name,
            *self.net_flags(robot_user(rid)),
            *self.robot_args,
        ]
        await self.launcher.spawn(robot_name(rid), "clustering.main", args, prefix)
        self.started.append(rid)

    def running(self, name: str) -> bool:
        child = self.launcher.children.get(name)
        return child is not None and child.process.returncode is None

    def live_robots(self) -> list[int]:
        """Robots whose process runs and that no other fault holds."""
        return sorted(r for r in self.started if self.running(robot_name(r)) and r not in self.busy)

    def next_id(self) -> int:
        return max(self.started, default=0) + 1

    def signal(self, name: str, sig: int) -> None:
        self.launcher.signal(name, sig)

    async def kill(self, name: str) -> None:
        """kill -9 and reap; a robot's death is remembered for the invariants."""
        stamp = time.time()
        self.launcher.signal(name, signal.SIGKILL)
        await self.launcher.wait(name)
        if name.startswith("robot "):
            self.dead[int(name.split()[1])] = stamp

    async def set_link(self, rid: int, up: bool) -> None:
        assert self.topology is not None
        await asyncio.to_thread(self.topology.set_link, rid, up)

    async def shutdown(self) -> None:
        """Undo what a fault may have left (stopped processes, cut links), then stop all."""
        for rid in self.started:
            if self.running(robot_name(rid)):
                self.launcher.signal(robot_name(rid), signal.SIGCONT)
        if self.topology is not None:
            for host in self.topology.partitioned():
                await asyncio.to_thread(self.topology.set_link, host, True)
        await self.launcher.shutdown()
