"""A secured swarm (router, world, two robots, each with its swarm-keys credentials) and
foreign Zenoh sessions to attack it with (docs/protocol.md, "Security")."""

from __future__ import annotations

import asyncio
import json
import time
import uuid
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import pytest_asyncio
import zenoh

from robotics.launcher import Launcher
from tests.helpers import WAIT_S
from world import net
from world.protocol import Keys

ROBOTS = (1, 2)
WORLD_ARGS = [
    *("--arena", "1.6x1.6", "--cubes", "6", "--seed", "3", "--clock", "lockstep"),
    *("--no-noise", "--log-level", "WARNING", "--straggler-timeout", "30"),
]


@dataclass
class Heard:
    """Every put the operator's `**` subscription was sent, in order."""

    samples: list[tuple[str, bytes]] = field(default_factory=list)
    new: asyncio.Event = field(default_factory=asyncio.Event)

    def on(self, sample: zenoh.Sample) -> None:
        self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))
        self.new.set()

    def on_key(self, suffix: str) -> list[bytes]:
        return [p for k, p in self.samples if k.endswith(suffix)]


@dataclass
class SecureSwarm:
    launcher: Launcher
    keys: Keys
    operator: zenoh.Session
    heard: Heard
    out_dir: Path
    sessions: list[zenoh.Session] = field(default_factory=list)

    def session_as(self, user: str, password: str | None = None) -> zenoh.Session:
        """A foreign process logging in as `user` (with its password, or `password`)."""
        assert self.launcher.deployment is not None
        conf = zenoh.Config.from_file(str(self.launcher.deployment.config(user)))
        if password is not None:
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
        session = zenoh.open(conf)
        self.sessions.append(session)
        return session

    def clock_t(self) -> float:
        ticks = self.heard.on_key("/clock")
        return float(json.loads(ticks[-1])["t"]) if ticks else 0.0

    async def advance(self, seconds: float = 1.0) -> None:
        """Until the world's clock, as the operator hears it, moves on by `seconds`: by then
        a put made before has long passed the router (or been dropped by it)."""
        target = self.clock_t() + seconds
        async with asyncio.timeout(WAIT_S):
            while self.clock_t() < target:
                self.heard.new.clear()
                await self.heard.new.wait()

    async def status(self) -> dict[str, Any]:
        """admin/status, asked again until the world answers (it may still be starting)."""
        deadline = time.monotonic() + WAIT_S
        while True:
            replies = await net.query(self.operator, self.keys.admin("status"), b"{}", 5.0)
            if replies and replies[0].ok is not None:
                data: dict[str, Any] = json.loads(replies[0].ok.payload.to_bytes())
                return data
            assert time.monotonic() < deadline, "the operator reaches admin/status"
            await asyncio.sleep(0.2)

    async def wait_alive(self, ids: set[int]) -> None:
        deadline = time.monotonic() + WAIT_S
        while True:
            robots = (await self.status())["robots"]
            if ids <= {r["id"] for r in robots if r["status"] == "alive" and r["token"]}:
                return
            assert time.monotonic() < deadline, f"robots {ids} alive: {robots}"
            await asyncio.sleep(0.2)

    async def goes_on(self) -> None:
        """The swarm carries on: its clock advances and both robots hold their bodies,
        and each keeps acking the world's rounds."""
        await self.wait_alive(set(ROBOTS))
        acks = {r: len(self.heard.on_key(f"/robot/{r}/ack")) for r in ROBOTS}
        await self.advance(1.0)
        await self.wait_alive(set(ROBOTS))
        for r in ROBOTS:
            assert len(self.heard.on_key(f"/robot/{r}/ack")) > acks[r], f"robot {r} acks"


@pytest_asyncio.fixture(scope="module", loop_scope="module")
async def swarm(tmp_path_factory: pytest.TempPathFactory) -> AsyncIterator[SecureSwarm]:
    launcher = Launcher(world_name=f"sec-{uuid.uuid4().hex[:6]}", echo=False, robot_ids=range(4))
    out_dir = tmp_path_factory.mktemp("world-out")
    try:
        await launcher.start_world([*WORLD_ARGS, "--out-dir", str(out_dir)])
        operator = launcher.open_session("operator")
        heard = Heard()
        loop = asyncio.get_running_loop()
        keys = Keys(launcher.world_name)
        sub = operator.declare_subscriber(f"{keys.root}/**", net.to_loop(loop, heard.on))
        deployed = SecureSwarm(launcher, keys, operator, heard, out_dir)
        for rid in ROBOTS:
            await launcher.start_robot(rid, ["--strategy", "wander", "--autostart"])
        await deployed.wait_alive(set(ROBOTS))
        await deployed.advance(1.0)
        yield deployed
        sub.undeclare()
        for s in [*deployed.sessions, operator]:
            s.close()
    finally:
        await launcher.shutdown()
