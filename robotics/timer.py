"""Timer (thesis 5.3): simulated time, and this robot's part in the lockstep protocol.

All robot code waits through `Timer.sleep`, in simulated seconds, so one program runs
unchanged in both clock modes (docs/protocol.md, "Clock"):

- realtime: the robot's tick (`robot/<id>/tick`) gives (t, speed); between ticks `now()` runs
  on at `speed` x wall time, and a sleep is a wall-clock wait for the remaining share.
- lockstep: time moves only with the world's ticks.  After a tick wakes the sleepers
  that are due, the Timer waits until the robot is *quiescent*: no world request in
  flight and no ready callback on the event loop, i.e. every task is blocked on
  simulated time or on input (radio, keys).  Then it acks the tick with the earliest
  time it next needs (its first sleeper or radio delivery), so the world may skip
  straight to it, as a federate's time-advance request works in HLA (IEEE 1516).
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import json
import logging
import math
import time
import weakref
from typing import Any

import zenoh

from robotics.link import Reply, WorldLink
from world.errors import PayloadError
from world.guard import Rejections
from world.net import to_loop
from world.protocol import dumps, get_float, get_int, get_str, loads

log = logging.getLogger("swarm.robot")
MAX_SETTLE_PASSES = 100_000
RESOLUTION_S = 0.1
"""Sleeps end on multiples of 100 ms of simulated time, as RoBIOS timers ran on fixed ticks.

Aligning every robot's wake-ups on one grid bounds the lockstep rounds to ten per
simulated second, however many robots and tasks there are."""


_SPINNING: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, int] = weakref.WeakKeyDictionary()
"""Per event loop, how many Timers are in `_settle`'s spin right now: bookkeeping of the
loop, shared by every robot on it, not state of any robot."""


def _frame_of(msg: dict[str, Any], sample: zenoh.Sample) -> Reply | None:
    """The camera frame a tick carries: its `frame` header and the raw image attached."""
    meta = msg.get("frame")
    if meta is None:
        return None
    if not isinstance(meta, dict) or sample.attachment is None:
        raise PayloadError("a tick's 'frame' needs a JSON object and the image attached")
    return Reply(meta, sample.attachment.to_bytes())


def _ready_callbacks(loop: asyncio.AbstractEventLoop) -> int:
    """Callbacks scheduled to run now: CPython's event loops keep them in `_ready`."""
    return len(getattr(loop, "_ready", ()))


class Timer:
    """Simulated clock of one robot, fed by the world's ticks on its own key.

    A lockstep tick also brings the round's sensor reading, handed to the WorldLink."""

    def __init__(self, session: zenoh.Session, link: WorldLink) -> None:
        self.session, self.link = session, link
        self.t = 0.0
        self.seq = 0
        self.mode = "unknown"
        self.speed = 1.0
        self.dt = 0.01
        self.paused = False
        self.started = asyncio.Event()
        self._clocked = asyncio.Event()
        self._clock_instance = ""
        """The world run the last clock message came from: which world `t` is from."""
        self._wall_at_tick = time.monotonic()
        self._sleepers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._holds: list[float] = []
        self._order = itertools.count()
        self._tick = asyncio.Event()
        self._acked: tuple[int, str] = (-1, "")
        """The last tick acked, as (seq, world instance): a resumed world counts seq afresh."""
        self._rejections = Rejections(log)
        self._sub: zenoh.Subscriber | None = None

    def declare(self) -> None:
        loop = asyncio.get_running_loop()
        self._sub = self.session.declare_subscriber(
            self.link.keys.tick(self.link.robot_id), to_loop(loop, self._on_clock)
        )

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    # reading -----------------------------------------------------------------------------------
    def now(self) -> float:
        """Current simulated time in seconds."""
        if self.mode == "realtime" and not self.paused:
            return self.t + (time.monotonic() - self._wall_at_tick) * self.speed
        return self.t

    # waiting -----------------------------------------------------------------------------------
    async def sleep(self, seconds: float) -> None:
        """Wait `seconds` of simulated time, ending on the next multiple of RESOLUTION_S."""
        while not self._clock_is_current():
            # Until a clock message of the world this robot registered with has come, `now()`
            # is not its time (0 at start, the old world's after a restart): a robot joining a
            # world at t = 500 s would otherwise wake at once from its first sleep.
            self._clocked.clear()
            await self._clocked.wait()
        await self.sleep_until(self.now() + max(seconds, 1e-6))

    def _clock_is_current(self) -> bool:
        """The last clock message came from the world run this robot is registered with.

        Told by the world's `instance`, not by the order of events: the old world's last
        tick can arrive after the robot has seen its token go (the token's DELETE overtook
        it, seen in CI), and a count of outages would then take that tick's `t` as the new
        world's."""
        return (
            self.link.registered.is_set()
            and self.started.is_set()
            and self._clock_instance == self.link.instance
        )

    async def sleep_until(self, deadline: float) -> None:
        if not math.isfinite(deadline):
            raise ValueError(f"cannot sleep until {deadline}")
        deadline = self._on_grid(deadline)
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        heapq.heappush(self._sleepers, (deadline, next(self._order), fut))
        handle = None
        if self.mode == "realtime":
            handle = loop.call_later(max(0.0, (deadline - self.now()) / self.speed), self._wake_due)
        try:
            await fut
        finally:
            if handle is not None:
                handle.cancel()

    async def wait_for(self, aw: Any, timeout: float, late_is_timeout: bool = False) -> Any:
        """Await `aw` for at most `timeout` simulated seconds; TimeoutError after that.

        With `late_is_timeout`, an `aw` that finished only at the deadline's tick counts as
        timed out even if the event loop got to it before the sleeper: in lockstep both wake
        in one tick, in an order that network timing decides, and a caller whose next request
        depends on which came first would make a seeded run diverge.  Leave it off where the
        result must not be lost (a key press)."""
        task = asyncio.ensure_future(aw)
        finished_at: list[float] = []
        task.add_done_callback(lambda _: finished_at.append(self.now()))
        deadline = self._on_grid(self.now() + max(timeout, 1e-6))
        sleeper = asyncio.ensure_future(self.sleep_until(deadline))
        try:
            await asyncio.wait({task, sleeper}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            sleeper.cancel()
        if task.done():
            # Its done callback may not have run yet: then it finished just now.
            at = finished_at[0] if finished_at else self.now()
            if not late_is_timeout or at < deadline - 1e-9:
                return task.result()
        task.cancel()
        raise TimeoutError(f"nothing within {timeout} simulated seconds")

    @staticmethod
    def _on_grid(t: float) -> float:
        return math.ceil(t / RESOLUTION_S - 1e-9) * RESOLUTION_S

    def hold(self, until: float) -> None:
        """Keep the world from skipping past `until` (an outgoing radio delivery)."""
        heapq.heappush(self._holds, until)

    def next_needed(self) -> float | None:
        """The earliest simulated time at which this robot has work due."""
        while self._sleepers and self._sleepers[0][2].done():
            heapq.heappop(self._sleepers)
        while self._holds and self._holds[0] <= self.t:
            heapq.heappop(self._holds)
        candidates = [s[0] for s in self._sleepers[:1]] + self._holds[:1]
        return min(candidates) if candidates else None

    def _wake_due(self) -> None:
        now = self.now()
        while self._sleepers and self._sleepers[0][0] <= now + 1e-9:
            fut = heapq.heappop(self._sleepers)[2]
            if not fut.done():
                fut.set_result(None)

    # the world's clock ----------------------------------------------------------------------------
    def _on_clock(self, sample: zenoh.Sample) -> None:
        try:
            msg = loads(sample.payload.to_bytes())
            t = get_float(msg, "t", lo=0.0, hi=1e12)
            seq = get_int(msg, "seq", lo=0, hi=2**62)
            mode = get_str(msg, "mode", choices=("lockstep", "realtime"))
            speed = get_float(msg, "speed", lo=1e-3, hi=1e4)
            dt = get_float(msg, "dt", lo=1e-4, hi=1.0, default=0.01)
            paused = bool(msg.get("paused", False))
            instance = get_str(msg, "instance", max_len=64)
            frame = _frame_of(msg, sample) if mode == "lockstep" else None
        except (PayloadError, json.JSONDecodeError) as exc:
            self._rejections.reject("clock", str(exc))
            return
        if instance == self._clock_instance and mode == self.mode:
            if not self._plausible(t - self.t, mode, dt):
                self._rejections.reject(
                    "clock", f"a tick moving the clock {t - self.t:+.3f} s from {self.t:.3f} s"
                )
                return
        elif t < self.t - 1e-9 and mode == self.mode:
            log.info(
                "robot %d: the world's clock went back to %.2f s (restarted world)",
                self.link.robot_id,
                t,
            )
        self.t, self.seq, self.mode, self.speed, self.paused = t, seq, mode, speed, paused
        self.dt = dt
        self._wall_at_tick = time.monotonic()
        self._clock_instance = instance
        self.link.on_tick(instance, msg.get("state") if mode == "lockstep" else None, frame)
        self.started.set()
        self._clocked.set()
        self._wake_due()
        if mode == "lockstep":
            self._tick.set()

    def _plausible(self, step: float, mode: str, dt: float) -> bool:
        """Within one run of the world its clock never goes back, and in lockstep it moves
        at most `max_skip` (and a step) per round: a tick that breaks this is forged or
        corrupt, and taking it would freeze or scramble this robot's time."""
        if step < -1e-9:
            return False
        return mode != "lockstep" or step <= max(self.link.max_skip, dt) + 2 * dt + 1e-6

    async def run_lockstep(self) -> None:
        """Task: ack every lockstep tick once the robot is quiescent (see module docstring)."""
        loop = asyncio.get_running_loop()
        while True:
            await self._tick.wait()
            self._tick.clear()
            if self.mode != "lockstep":
                continue
            if not self.link.registered.is_set():
                # A tick can overtake the registration reply, and the world may already
                # count on this robot in it: ack it once registered, or the round stalls
                # until the straggler timeout.
                await self.link.registered.wait()
            await self._settle(loop)
            if not self._clock_is_current() or (self.seq, self.link.instance) == self._acked:
                continue
            self._acked = (self.seq, self.link.instance)
            ack = {"seq": self.seq, "next_t": self.next_needed()}
            if self.link.frame_at is not None:
                ack["frame_at"], self.link.frame_at = self.link.frame_at, None
            self.session.put(self.link.keys.ack(self.link.robot_id), dumps(ack))

    async def _settle(self, loop: asyncio.AbstractEventLoop) -> None:
        """Until nothing of this robot can run: no request in flight, and nothing ready on
        the loop but the spin of other robots' Timers settling on the same loop (tests run
        several robots in one process; each one's spin is one ready callback)."""
        for _ in range(MAX_SETTLE_PASSES):
            _SPINNING[loop] = _SPINNING.get(loop, 0) + 1
            try:
                await asyncio.sleep(0)
            finally:
                _SPINNING[loop] -= 1
            if self.link.in_flight:
                await self.link.idle.wait()
                continue
            if _ready_callbacks(loop) <= _SPINNING.get(loop, 0):
                return
        log.warning("robot %d: tasks never settled within a tick", self.link.robot_id)
