"""Robot lifecycle with real robot processes: `kill -9` makes the body inert within 100 ms.

A robot process holds a liveliness token on its own Zenoh session.  When the kernel ends it,
it closes the process' TCP link to the world, Zenoh drops the token at once (no lease has to
expire: that would take world.net.LEASE_MS = 3 s) and the world makes the body inert.

Timing: the world runs in this process, so the wall stamp of its `robot_dead` event, taken
when it made the body inert, is on the same clock as the kill.  A pidfd tells when the kernel
actually ended the process, and a second session stamps the token's deletion; both are taken
on threads, so this loop's scheduling is in none of them.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import select
import sys
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

import pytest
import zenoh

from tests.helpers import WAIT_S, RunningWorld, Watch
from world.model import NoiseModel, Scenario
from world.net import to_loop
from world.protocol import Keys
from world.sim import ALIVE, INERT

pytestmark = pytest.mark.slow

DETECTION_LIMIT_S = 0.100
DELIVERY_MARGIN_S = 0.050
"""The observer's stamp adds the event's trip through Zenoh and this loop to the detection."""
PROMPT_EXIT_S = 0.020
"""A kill the kernel carried out at once: then the whole kill-to-inert time must be < 100 ms."""
BRAKING_M = 0.005
"""An inert body coasts to rest on floor friction: v^2 / (2 mu g) = 2.5 mm from 0.2 m/s."""

ROBOT = r"""
import asyncio, json, secrets, sys
from world import net
from world.protocol import Keys, dumps

async def main(port: int, world: str, rid: int, x: float, y: float, v: float, w: float) -> None:
    loop = asyncio.get_running_loop()
    session = net.open_session(net.NetOptions(connect=(f"tcp/127.0.0.1:{port}",)))
    keys = Keys(world)
    token = session.liveliness().declare_token(keys.alive(rid))
    ack = session.declare_publisher(keys.ack(rid))
    state = {"registered": False, "clock": None, "acked": -1}

    def send_ack() -> None:
        clock = state["clock"]
        if state["registered"] and clock and clock["seq"] != state["acked"]:
            state["acked"] = clock["seq"]
            # A robot that wakes every 50 ms: the world does not race ahead of the test.
            next_t = clock["t"] + 0.05
            ack.put(dumps({"seq": clock["seq"], "next_t": next_t}))

    def on_clock(sample) -> None:
        state["clock"] = json.loads(sample.payload.to_bytes())
        send_ack()

    clock_sub = session.declare_subscriber(keys.clock, net.to_loop(loop, on_clock))

    async def ask(key: str, msg: dict) -> dict:
        while True:  # the world may not have seen the token yet
            replies = await net.query(session, key, dumps(msg), timeout=2.0)
            if replies and replies[0].ok is not None:
                return json.loads(replies[0].ok.payload.to_bytes())
            await asyncio.sleep(0.02)

    await ask(keys.register(rid), {"claim": secrets.token_hex(16), "pose": [x, y, 0.0]})
    state["registered"] = True
    send_ack()
    await ask(keys.drive(rid), {"cmd": "speed", "v": v, "w": w})
    print("ready", flush=True)
    await asyncio.Event().wait()

asyncio.run(main(int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), *map(float, sys.argv[4:])))
"""


async def spawn_robot(
    world: RunningWorld, robot_id: int, x: float, y: float, v: float, w: float
) -> asyncio.subprocess.Process:
    """A robot process that registers at (x, y, 0) and drives a circle at (v, w)."""
    return await asyncio.create_subprocess_exec(
        sys.executable,
        "-c",
        ROBOT,
        str(world.port),
        world.keys.world,
        str(robot_id),
        *(str(a) for a in (x, y, v, w)),
        stdout=asyncio.subprocess.PIPE,
    )


async def wait_ready(proc: asyncio.subprocess.Process) -> None:
    assert proc.stdout is not None
    async with asyncio.timeout(WAIT_S):
        line = await proc.stdout.readline()
    assert line.strip() == b"ready", line


class DeathClock:
    """Arrival times of `robot_dead` events and of liveliness token deletions, both stamped on
    Zenoh's callback thread (so this loop's scheduling is not in them)."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.deaths: dict[int, tuple[float, dict[str, Any]]] = {}
        self.token_gone: dict[str, float] = {}
        self._arrived = asyncio.Event()
        loop = asyncio.get_running_loop()
        deliver = to_loop(loop, self._record)

        def on_event(sample: zenoh.Sample) -> None:
            deliver((time.monotonic(), sample.payload.to_bytes()))

        def on_token(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                self.token_gone.setdefault(str(sample.key_expr), time.monotonic())

        self._subs = [
            session.declare_subscriber(keys.events, on_event),
            session.liveliness().declare_subscriber(keys.alive("*"), on_token),
        ]

    def _record(self, item: tuple[float, bytes]) -> None:
        stamp, data = item
        msg = json.loads(data)
        if msg["event"] == "robot_dead":
            self.deaths.setdefault(msg["id"], (stamp, msg))
            self._arrived.set()

    async def wait(self, robot_id: int) -> tuple[float, dict[str, Any]]:
        async with asyncio.timeout(WAIT_S):
            while robot_id not in self.deaths:
                self._arrived.clear()
                await self._arrived.wait()
        return self.deaths[robot_id]


def pose_of(truth: dict[str, Any], robot_id: int) -> list[float] | None:
    return next((r["pose"] for r in truth["robots"] if r["id"] == robot_id), None)


@dataclass
class Detection:
    """Delays after the kill: the token's deletion seen by another session, the world marking
    the body inert (its event's wall stamp: same process, same clock, so exact), and the
    `robot_dead` event reaching this test."""

    exited: float
    token_gone: float
    by_world: float
    observed: float

    def __str__(self) -> str:
        return (
            f"process gone {self.exited * 1e3:.1f} ms, token gone {self.token_gone * 1e3:.1f} ms,"
            f" body inert {self.by_world * 1e3:.1f} ms (world's stamp),"
            f" robot_dead received {self.observed * 1e3:.1f} ms"
        )


async def kill_and_time(
    proc: asyncio.subprocess.Process, deaths: DeathClock, world: RunningWorld, robot_id: int
) -> tuple[Detection, dict[str, Any]]:
    """SIGKILL the robot process and time what follows."""
    exit_stamp = ExitStamp(proc.pid)
    wall_kill = time.time()
    t_kill = time.monotonic()
    proc.kill()
    stamp, event = await deaths.wait(robot_id)
    await proc.wait()
    exited = exit_stamp.result() - t_kill
    gone = deaths.token_gone.get(world.keys.alive(robot_id), math.inf)
    return Detection(exited, gone - t_kill, event["wall"] - wall_kill, stamp - t_kill), event


class ExitStamp:
    """When the kernel has finished a process (its pidfd turns readable), which is when its
    sockets are closed; taken on a thread of its own, without reaping the process."""

    def __init__(self, pid: int) -> None:
        self._fd = os.pidfd_open(pid)
        self._stamp = math.inf
        self._thread = threading.Thread(target=self._wait, daemon=True)
        self._thread.start()

    def _wait(self) -> None:
        select.select([self._fd], [], [], WAIT_S)
        self._stamp = time.monotonic()

    def result(self) -> float:
        self._thread.join(WAIT_S)
        os.close(self._fd)
        return self._stamp


def check_detection(label: str, d: Detection) -> None:
    """The 100 ms are the world's: they run from the moment the kernel has ended the process
    (and so closed its sockets).  On a quiet machine that is within a few ms of the kill and the
    kill-to-inert time is checked as well; on an overloaded one the kernel itself was seen to
    take 50-350 ms to get round to ending a killed process, with the token gone and the body
    inert within 1-2 ms after that, which is no fault of the world's."""
    print(f"\n{label} kill -9: {d}")
    assert d.by_world - d.exited < DETECTION_LIMIT_S, f"{label}: {d}"
    assert d.observed - d.exited < DETECTION_LIMIT_S + DELIVERY_MARGIN_S, f"{label}: {d}"
    if d.exited < PROMPT_EXIT_S:
        assert d.by_world < DETECTION_LIMIT_S, f"{label}: {d}"


async def test_kill_9_makes_the_body_inert_within_100ms(
    world_factory: Callable[..., Awaitable[RunningWorld]],
) -> None:
    world = await world_factory(Scenario(noise=NoiseModel.off()), truth_hz=20.0, speed=10.0)
    c = world.client()
    deaths = DeathClock(c, world.keys)
    truth = Watch(c, world.keys.truth)
    # Two circles that stay clear of each other and of the walls, however long the run.
    starts = {1: (0.6, 0.3), 2: (1.4, 1.0)}
    victim = await spawn_robot(world, 1, *starts[1], v=0.2, w=0.5)
    survivor = await spawn_robot(world, 2, *starts[2], v=0.2, w=-1.0)
    try:
        await asyncio.gather(wait_ready(victim), wait_ready(survivor))

        def both_moving(m: dict[str, Any]) -> bool:
            for rid, (x, y) in starts.items():
                p = pose_of(m, rid)
                if p is None or math.hypot(p[0] - x, p[1] - y) < 0.02:
                    return False
            return True

        await truth.wait_for(both_moving)
        assert world.sim.record(1).status == ALIVE

        survivor_then = world.sim.arena.robot_pose(2)
        detection, event = await kill_and_time(victim, deaths, world, 1)
        mark = len(truth.messages)
        check_detection("robot 1", detection)
        status = await world.admin(c, "status")
        assert {"id": 1, "status": INERT, "token": False} in status["robots"]

        # The dead body stays where it died (after braking), the survivor keeps driving.
        death_pose = event["detail"]["pose"]
        # Truth comes at a wall-clock rate: a loaded machine fits fewer messages into a
        # simulated second, so watch long enough to see several whatever the load.
        later = await truth.wait_for(lambda m: m["t"] >= event["t"] + 5.0, start=mark)
        after = [pose_of(m, 1) for m in truth.messages[mark:] if m["t"] >= event["t"] + 0.5]
        assert len(after) >= 3 and all(p == after[0] for p in after), "an inert body never drifts"
        pose = pose_of(later, 1)
        assert pose is not None
        assert math.hypot(pose[0] - death_pose[0], pose[1] - death_pose[1]) < BRAKING_M
        survivor_now = world.sim.arena.robot_pose(2)
        moved = math.hypot(survivor_now.x - survivor_then.x, survivor_now.y - survivor_then.y)
        assert moved > 0.1, "the other robot carries on"
        assert world.sim.record(2).status == ALIVE

        detection, _ = await kill_and_time(survivor, deaths, world, 2)
        check_detection("robot 2", detection)
        assert world.sim.record(2).status == INERT
    finally:
        for proc in (victim, survivor):
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
