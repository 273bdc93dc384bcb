"""Starting a router, a world and N robots as child processes, and tearing them all down.

Every process connects to the router (`swarm-router`), and robots are its Zenoh clients:
the radio between robots goes on while the world is down (DESIGN rule 2), and N robots
cost N links rather than a mesh of peers (docs/decisions.md, "Robots are Zenoh clients").

A launch is secure unless asked otherwise: it issues a fresh deployment (`swarm-keys`:
TLS, one password per process, the router's access policy) into a private temporary
directory, starts every child with its own credentials, and deletes them at shutdown.

Children are started with `asyncio.create_subprocess_exec` (fork and exec at once: no
child ever runs Python code inherited from a process holding a Zenoh session).  Their
output is streamed with a name prefix.  On exit, Ctrl-C or SIGTERM every child gets
SIGTERM, then SIGKILL after a grace period; and each child watches its launcher
(SWARM_PARENT_PID), so none is orphaned even if the launcher is killed with -9.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import shutil
import signal
import socket
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from robotics.runtime import PARENT_ENV
from world import net
from world.security import Deployment, robot_user

log = logging.getLogger("swarm.launch")
GRACE_S = 5.0
ROUTER_UP_S = 30.0
"""Wall seconds the router may take to accept connections."""


def free_port() -> int:
    """A port free for TCP and for UDP on loopback (a router may listen on either)."""
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            try:
                u.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port


def listening(pid: int, port: int, transport: str) -> bool:
    """Whether process `pid` (in whatever network namespace it runs) has a socket bound to
    `port`: a TCP one listening, or for QUIC a UDP one.  Read from /proc, so it works for
    UDP, which no connection attempt could tell, and across namespaces."""
    kind, state = ("udp", "07") if transport == "quic" else ("tcp", "0A")
    for table in (kind, f"{kind}6"):
        try:
            lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, st = line.split()[1], line.split()[3]
            if int(local.rsplit(":", 1)[1], 16) == port and st == state:
                return True
    return False


@dataclass
class Child:
    name: str
    process: asyncio.subprocess.Process
    pump: asyncio.Task[None]


@dataclass
class Launcher:
    """One local swarm: a router on `port`, a world and robots connected to it."""

    port: int = field(default_factory=free_port)
    """The router's port: the one endpoint every process connects to."""
    host: str = "127.0.0.1"
    """The router's address (a network namespace's, for a multi-host run)."""
    world_name: str = "default"
    echo: bool = True
    secure: bool = True
    transport: str = "tls"
    """A secure launch's link: TLS over TCP, or QUIC (`quic`); docs/decisions.md,
    "Secure links: TLS over TCP, or QUIC"."""
    robot_ids: Sequence[int] = range(0, 65)
    """The robot ids a secure launch issues credentials for."""
    children: dict[str, Child] = field(default_factory=dict)
    deployment: Deployment | None = None

    @property
    def endpoint(self) -> str:
        return f"{self.transport if self.secure else 'tcp'}/{self.host}:{self.port}"

    def prepare(self) -> None:
        """Issue this launch's credentials (once; `start_router` does it if needed)."""
        if self.secure and self.deployment is None:
            root = Path(tempfile.mkdtemp(prefix="swarm-keys-")) / "deployment"
            self.deployment = Deployment.init(
                root, self.robot_ids, hosts=[self.host], listen=self.endpoint, connect=self.endpoint
            )

    def _config(self, user: str) -> Path:
        self.prepare()
        assert self.deployment is not None
        return self.deployment.config(user)

    def net_flags(self, user: str) -> list[str]:
        """The command-line flags that connect a child as `user` (`world`, `operator`,
        `observer` or `robot-<id>`)."""
        if not self.secure:
            return ["--connect", self.endpoint]
        return ["--zenoh-config", str(self._config(user))]

    def net_options(self, user: str) -> net.NetOptions:
        """How a session in this process joins the launch as `user`."""
        if not self.secure:
            return net.NetOptions(connect=(self.endpoint,))
        return net.NetOptions(config_file=str(self._config(user)), mode=None)

    def joining(self) -> str:
        """How another process joins this launch as the operator (for the log)."""
        if not self.secure:
            return f"--connect {self.endpoint}"
        return f"--zenoh-config {self._config('operator')} (deleted at exit)"

    def open_session(self, user: str = "operator") -> zenoh.Session:
        return net.open_session(self.net_options(user))

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env[PARENT_ENV] = str(os.getpid())
        env.setdefault("PYTHONUNBUFFERED", "1")
        return env

    async def spawn(
        self, name: str, module: str, args: Sequence[str], prefix: Sequence[str] = ()
    ) -> Child:
        """Start `python -m module args`; `prefix` runs it through a wrapper that execs it
        (`ip netns exec NS`), so the pid is still the Python process's."""
        if name in self.children and self.children[name].process.returncode is None:
            raise ValueError(f"{name} is already running")
        proc = await asyncio.create_subprocess_exec(
            *prefix,
            sys.executable,
            "-m",
            module,
            *args,
            env=self._env(),
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
        )
        child = Child(name, proc, asyncio.create_task(self._pump(name, proc)))
        self.children[name] = child
        return child

    def router_flags(self) -> list[str]:
        """Where the router listens: its config's endpoint, or `endpoint` in plain TCP."""
        return self.net_flags("router") if self.secure else ["--listen", self.endpoint]

    def world_flags(self) -> list[str]:
        """How the world joins: a secure world is a client and listens on nothing that
        bypasses the router; a plain one is a peer listening on the router's host."""
        if self.secure:
            return self.net_flags("world")
        return ["--connect", self.endpoint, "--listen", f"tcp/{self.host}:0"]

    async def start_router(self) -> Child:
        """The router on `endpoint`, once it accepts connections."""
        child = await self.spawn(
            "router", "world.router", [*self.router_flags(), "--log-level", "WARNING"]
        )
        await self.router_up(child)
        return child

    async def router_up(self, child: Child, timeout: float = ROUTER_UP_S) -> None:
        """Until the router's socket is bound (RuntimeError after `timeout`)."""
        deadline = asyncio.get_running_loop().time() + timeout
        proto = self.endpoint.split("/", 1)[0]
        while not listening(child.process.pid, self.port, proto):
            if child.process.returncode is not None:
                raise RuntimeError("swarm-router exited at start")
            if asyncio.get_running_loop().time() > deadline:
                raise RuntimeError(f"swarm-router is not up on {self.endpoint}")
            await asyncio.sleep(0.05)

    async def start_world(self, args: Sequence[str] = ()) -> Child:
        """The world (and the router first, if it is not running yet)."""
        if "router" not in self.alive():
            await self.start_router()
        flags = ["--world", self.world_name, *self.world_flags(), *args]
        return await self.spawn("world", "world.cli", flags)

    async def start_robot(self, robot_id: int, args: Sequence[str] = ()) -> Child:
        return await self.spawn(
            f"robot {robot_id}",
            "clustering.main",
            [
                *("--id", str(robot_id), "--world", self.world_name),
                *self.net_flags(robot_user(robot_id)),
                *args,
            ],
        )

    async def _pump(self, name: str, proc: asyncio.subprocess.Process) -> None:
        assert proc.stdout is not None
        async for raw in proc.stdout:
            if self.echo:
                sys.stdout.write(f"[{name}] {raw.decode(errors='replace')}")
                sys.stdout.flush()

    def signal(self, name: str, sig: int) -> None:
        proc = self.children[name].process
        if proc.returncode is None:
            proc.send_signal(sig)

    async def wait(self, name: str, timeout: float = GRACE_S) -> int | None:
        proc = self.children[name].process
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(timeout):
                return await proc.wait()
        return None

    def alive(self) -> list[str]:
        return [n for n, c in self.children.items() if c.process.returncode is None]

    async def shutdown(self) -> None:
        """SIGTERM robots, then the world, then the router; SIGKILL whatever is left after
        the grace period."""
        robots = [n for n in self.alive() if n not in ("world", "router")]
        for name in robots:
            self.signal(name, signal.SIGTERM)
        await asyncio.gather(*(self.wait(n) for n in robots))
        for name in ("world", "router"):
            if name in self.alive():
                self.signal(name, signal.SIGTERM)
                await self.wait(name)
        for name in self.alive():
            log.warning("%s did not stop in %.0f s; killing it", name, GRACE_S)
            self.signal(name, signal.SIGKILL)
            await self.wait(name)
        for child in self.children.values():
            with contextlib.suppress(asyncio.CancelledError):
                await child.pump
        if self.deployment is not None:
            shutil.rmtree(self.deployment.root.parent, ignore_errors=True)
            self.deployment = None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-launch",
        description="Start a world and N robot processes on this machine "
        "and stream their logs; Ctrl-C stops them all.",
    )
    p.add_argument("--robots", type=int, default=4, help="number of robots (default 4)")
    p.add_argument("--strategy", default="wander", help="robot strategy (default wander)")
    p.add_argument(
        "--port",
        type=int,
        default=0,
        help="the router's TCP port on 127.0.0.1 (default: a free one)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        help="plain TCP, no credentials and no access control (default: TLS and a fresh "
        "deployment of credentials, deleted at exit)",
    )
    p.add_argument(
        "--world-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra argument for swarm-world, repeatable (e.g. --world-arg=--clock=realtime)",
    )
    p.add_argument(
        "--robot-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra argument for every swarm-robot, repeatable",
    )
    return p


async def launch(args: argparse.Namespace) -> int:
    launcher = Launcher(port=args.port or free_port(), secure=not args.insecure)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await launcher.start_world(args.world_arg)
        log.info("swarm-ctl and swarm-view join with %s", launcher.joining())
        for rid in range(1, args.robots + 1):
            await launcher.start_robot(
                rid, ["--strategy", args.strategy, "--autostart", *args.robot_arg]
            )
        world = launcher.children["world"].process
        waiter = asyncio.create_task(world.wait())
        stopper = asyncio.create_task(stop.wait())
        await asyncio.wait({waiter, stopper}, return_when=asyncio.FIRST_COMPLETED)
        waiter.cancel()
        stopper.cancel()
    finally:
        await launcher.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.robots < 0:
        print("swarm-launch: --robots cannot be negative", file=sys.stderr)
        return 2
    logging.basicConfig(level="INFO", format="%(asctime)s launch %(levelname)s %(message)s")
    return asyncio.run(launch(args))


if __name__ == "__main__":
    sys.exit(main())
