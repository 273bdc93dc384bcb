"""Test-side plumbing shared by every test package: in-process worlds, clients, robots.

Everything here runs on the test's event loop.  Zenoh callbacks only hand samples to the
loop (`world.net.to_loop`), as in the production code, and every wait is bounded by
`asyncio.timeout` on an event, never by a fixed sleep.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import json
import secrets
import socket
import sys
import time
import uuid
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import zenoh

from world import net, scenario
from world.model import NoiseModel, Scenario
from world.protocol import Keys, dumps
from world.server import WorldConfig, WorldServer
from world.sim import Simulation

BENCHMARKS = Path(__file__).parent.parent / "benchmarks"


def benchmark_script(name: str) -> ModuleType:
    """A script of `benchmarks/` (not a package) loaded as a module, to test its parts.

    It is registered in `sys.modules` as `benchmarks_<name>`, since dataclasses look their
    module up there.
    """
    key = f"benchmarks_{name}"
    spec = importlib.util.spec_from_file_location(key, BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    spec.loader.exec_module(module)
    return module


WAIT_S = 20.0
"""Upper bound of any wait on the world: generous, since only a failure ever reaches it."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


CLIENT_EXTRA = {"open/return_conditions/connect_scouted": False}
"""Zenoh's open otherwise waits up to its 500 ms scouting delay at random (seen with 1.10);
`client_session` waits for the one connection it needs instead."""


def client_session(port: int, peer: zenoh.ZenohId | None = None) -> zenoh.Session:
    """A peer session connected to the world on `port` (listening on an ephemeral port).

    With `peer` (the world session's zid) it returns only once that link is up.
    """
    session = net.open_session(
        net.NetOptions(connect=(f"tcp/127.0.0.1:{port}",), extra=CLIENT_EXTRA)
    )
    deadline = time.monotonic() + WAIT_S
    while peer is not None and peer not in session.info.peers_zid():
        if time.monotonic() > deadline:
            session.close()
            raise TimeoutError(f"no Zenoh link to tcp/127.0.0.1:{port}")
        time.sleep(0.001)  # the link takes about 2 ms on loopback
    return session


class ReplyError(Exception):
    """The world answered a query with an error reply."""

    def __init__(self, key: str, body: dict[str, Any]) -> None:
        super().__init__(f"{key}: {body.get('error')}: {body.get('message')}")
        self.key = key
        self.error = str(body.get("error", ""))
        self.message = str(body.get("message", ""))


class NoReply(Exception):
    """Nobody answered a query (the world's queryables are not known to this session yet)."""


def _json(data: bytes) -> dict[str, Any]:
    try:
        body = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError):
        return {"error": "undecodable", "message": repr(data[:200])}
    return body if isinstance(body, dict) else {"error": "not-an-object", "message": repr(body)}


async def ask(
    session: zenoh.Session,
    key: str,
    payload: dict[str, Any] | bytes | None = None,
    timeout: float = 5.0,
) -> zenoh.Sample:
    """One query that must get exactly one reply; an error reply raises `ReplyError`.

    A query that reached no queryable is sent again (the world's declarations may not have
    reached a new session yet) until `timeout`; then it raises `NoReply`.
    """
    data = dumps(payload) if isinstance(payload, dict) else payload
    deadline = time.monotonic() + timeout
    while not (replies := await net.query(session, key, data, timeout=timeout)):
        if time.monotonic() > deadline:
            raise NoReply(key)
        await asyncio.sleep(0.01)
    assert len(replies) == 1, f"{key}: {len(replies)} replies"
    reply = replies[0]
    if reply.ok is None:
        raise ReplyError(key, _json(reply.err.payload.to_bytes()))
    return reply.ok


async def ask_json(
    session: zenoh.Session, key: str, payload: dict[str, Any] | bytes | None = None
) -> dict[str, Any]:
    return _json((await ask(session, key, payload)).payload.to_bytes())


class Watch:
    """Collects every JSON message published on a key; `wait_for` awaits a matching one."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.key = key
        self.messages: list[dict[str, Any]] = []
        self._new = asyncio.Event()
        loop = asyncio.get_running_loop()
        self._sub = session.declare_subscriber(key, net.to_loop(loop, self._on_sample))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.messages.append(_json(sample.payload.to_bytes()))
        self._new.set()

    async def wait_for(
        self,
        predicate: Callable[[dict[str, Any]], bool],
        *,
        start: int = 0,
        timeout: float = WAIT_S,
    ) -> dict[str, Any]:
        """The first message from index `start` on that satisfies `predicate`."""
        seen = start
        async with asyncio.timeout(timeout):
            while True:
                for msg in self.messages[seen:]:
                    if predicate(msg):
                        return msg
                seen = len(self.messages)
                self._new.clear()
                await self._new.wait()

    def close(self) -> None:
        with contextlib.suppress(zenoh.ZError):
            self._sub.undeclare()


@dataclass
class RunningWorld:
    """A `WorldServer` serving on this loop, with what a test needs to reach it."""

    server: WorldServer
    session: zenoh.Session
    task: asyncio.Task[None]
    port: int
    keys: Keys
    clients: list[zenoh.Session] = field(default_factory=list)

    @property
    def sim(self) -> Simulation:
        return self.server.sim

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    def client(self) -> zenoh.Session:
        """A new client session; closed when the world is."""
        session = client_session(self.port, self.session.zid())
        self.clients.append(session)
        return session

    async def admin(self, session: zenoh.Session, op: str, **fields: Any) -> dict[str, Any]:
        """An admin operation: the payload carries only its fields (who may call it is the
        router's access policy; an in-process world has no router)."""
        return await ask_json(session, self.keys.admin(op), fields)

    async def stop(self) -> None:
        """Stop the server loop, then close it and every session (idempotent)."""
        if self.session.is_closed():
            return
        self.server.stop()
        try:
            async with asyncio.timeout(WAIT_S):
                await self.task
        finally:
            self.server.close()
            for s in self.clients:
                s.close()
            self.clients.clear()
            self.session.close()


async def start_world(
    port: int,
    scen: Scenario | None = None,
    *,
    sim: Simulation | None = None,
    world: str | None = None,
    **config: Any,
) -> RunningWorld:
    """Build a world (noise off, 5 seeded cubes by default) and run it in this loop.

    `config` holds `WorldConfig` fields.
    """
    if sim is None:
        if scen is None:
            scen = scenario.generate(cubes=5, seed=1, noise=NoiseModel.off())
        sim = Simulation(scen)
    keys = Keys(world or f"test-{uuid.uuid4().hex[:8]}")
    session = net.open_session(net.NetOptions(listen=(f"tcp/127.0.0.1:{port}",), connect=()))
    server = WorldServer(sim, keys, session, WorldConfig(**config))
    task = asyncio.create_task(server.run(), name=f"world {keys.world}")
    return RunningWorld(server, session, task, port, keys)


@contextlib.asynccontextmanager
async def running_world(port: int, *args: Any, **kwargs: Any) -> AsyncIterator[RunningWorld]:
    w = await start_world(port, *args, **kwargs)
    try:
        yield w
    finally:
        await w.stop()


async def wait_until(predicate: Callable[[], bool], timeout: float = WAIT_S) -> None:
    """Poll a cheap in-process condition every 10 ms, within `timeout`."""
    async with asyncio.timeout(timeout):
        while not predicate():
            await asyncio.sleep(0.01)


async def assert_steady(value: Callable[[], Any], duration: float = 0.2) -> Any:
    """Assert that `value()` does not change for `duration` wall seconds (polled every 20 ms).

    Only for checking that something does NOT happen; wait for things that do with `Watch`.
    """
    first = value()
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        await asyncio.sleep(0.02)
        assert value() == first
    return first


NextT = Callable[[dict[str, Any]], float | None]


class RobotClient:
    """A well-behaved robot process, minus the process: token, registration, drive, sensors.

    It acks every lockstep tick with `next_t(clock)` (None by default) while `acking`;
    set `acking = False` to play a hung robot.  Like robotics/link.py it sends its `claim`
    (one per client, as one per process) with every registration.
    """

    def __init__(
        self, session: zenoh.Session, keys: Keys, robot_id: int, next_t: NextT | None = None
    ) -> None:
        self.session, self.keys, self.id = session, keys, robot_id
        self.next_t: NextT = next_t or (lambda clock: None)
        self._acking = True
        self.claim = secrets.token_hex(16)
        self.registered = False
        """Whether a registration succeeded (acks go out only then)."""
        self.clock: dict[str, Any] | None = None
        self.clocks: list[dict[str, Any]] = []
        """Every tick received, in order (`wait_clock` only looks at the latest)."""
        self.acked = 0
        self._acked_seq = -1
        self._token: Any = None
        self._sub: Any = None
        self._pub: Any = None
        self._tick = asyncio.Event()

    # lifecycle -----------------------------------------------------------------------------
    def start(self) -> RobotClient:
        loop = asyncio.get_running_loop()
        self._token = self.session.liveliness().declare_token(self.keys.alive(self.id))
        self._pub = self.session.declare_publisher(self.keys.ack(self.id))
        self._sub = self.session.declare_subscriber(
            self.keys.clock, net.to_loop(loop, self._on_clock)
        )
        return self

    def close(self) -> None:
        for entity in (self._sub, self._pub, self._token):
            if entity is not None:
                with contextlib.suppress(zenoh.ZError):
                    entity.undeclare()
        self._sub = self._pub = self._token = None

    def drop_token(self) -> None:
        """Undeclare the liveliness token, as a dying process would."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None

    async def __aenter__(self) -> RobotClient:
        return self.start()

    async def __aexit__(self, *exc: object) -> None:
        self.close()

    # protocol ------------------------------------------------------------------------------
    async def register(
        self,
        pose: list[float] | None = None,
        *,
        claim: str | None = None,
        retry: bool = True,
        timeout: float = WAIT_S,
    ) -> dict[str, Any]:
        """Register (or reclaim); retries while the world has not seen the token.

        It sends `claim` (default: this client's own; "" sends none)."""
        claim = self.claim if claim is None else claim
        payload: dict[str, Any] = {"claim": claim} if claim else {}
        if pose is not None:
            payload["pose"] = pose
        async with asyncio.timeout(timeout):
            while True:
                try:
                    reply = await ask_json(self.session, self.keys.register(self.id), payload)
                except NoReply:
                    if not retry:
                        raise
                except ReplyError as exc:
                    if not (retry and "no liveliness token" in exc.message):
                        raise
                else:
                    self.registered = True
                    self._ack_latest()
                    return reply
                await asyncio.sleep(0.02)

    async def drive(self, cmd: str, **fields: Any) -> dict[str, Any]:
        payload = {"cmd": cmd, **fields}
        return await ask_json(self.session, self.keys.drive(self.id), payload)

    async def sensor(self, name: str) -> dict[str, Any]:
        return await ask_json(self.session, self.keys.sensor(self.id, name), {})

    async def camera(self) -> np.ndarray:
        sample = await ask(self.session, self.keys.sensor(self.id, "camera"), {})
        assert sample.attachment is not None
        meta = json.loads(sample.attachment.to_bytes())
        return np.frombuffer(sample.payload.to_bytes(), np.uint8).reshape(meta["shape"])

    # lockstep ------------------------------------------------------------------------------
    @property
    def acking(self) -> bool:
        return self._acking

    @acking.setter
    def acking(self, on: bool) -> None:
        self._acking = on
        self._ack_latest()

    def _on_clock(self, sample: zenoh.Sample) -> None:
        self.clock = _json(sample.payload.to_bytes())
        self.clocks.append(self.clock)
        self._tick.set()
        self._ack_latest()

    def _ack_latest(self) -> None:
        """Ack the latest tick once.  A tick can arrive before the registration reply has been
        handled, so registering (and resuming acks) acks it too, as robotics/timer.py does."""
        clock = self.clock
        if not (self._acking and self.registered and self._pub and clock):
            return
        if clock["seq"] == self._acked_seq:
            return
        self._acked_seq = clock["seq"]
        msg = {"seq": clock["seq"], "next_t": self.next_t(clock)}
        self._pub.put(dumps(msg))
        self.acked += 1

    async def wait_clock(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float = WAIT_S
    ) -> dict[str, Any]:
        """The first clock message (from now on, or the latest) that satisfies `predicate`."""
        async with asyncio.timeout(timeout):
            while self.clock is None or not predicate(self.clock):
                self._tick.clear()
                await self._tick.wait()
        return self.clock

    async def wait_done(self, timeout: float = WAIT_S) -> dict[str, Any]:
        """Poll the drive state until the running motion segment has ended."""
        async with asyncio.timeout(timeout):
            while True:
                state = await self.drive("state")
                if state["done"]:
                    return state
                await asyncio.sleep(0.01)
