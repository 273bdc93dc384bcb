"""`swarm-world`: the simulation served over Zenoh, with its clock and robot lifecycle.

Everything runs on one asyncio loop: Zenoh callbacks only schedule work on it, so the
simulation is single-threaded and a query is answered between physics steps.  The
protocol (keys, payloads, lockstep rounds) is specified in docs/protocol.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import secrets
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from world import checkpoint, protocol, scenario, snapshot
from world.errors import AuthError, PayloadError, UnknownRobotError, WorldError
from world.guard import LogLimiter, Rejections, TokenBucket
from world.model import Pose
from world.net import has_subscribers, liveliness_get, to_loop
from world.outdir import OutDir
from world.protocol import Keys, dumps, get_float, get_pose, get_str, loads
from world.sim import ALIVE, INERT, Simulation

log = logging.getLogger("swarm.world")
JSON = zenoh.Encoding.APPLICATION_JSON
MASS_DROP_WINDOW_S = 0.5
MASS_DROP_HOLD_S = 30.0
QUERY_RATE_PER_ROBOT = 2000.0
"""`drive` and `sensor` queries (but camera) per robot id and wall second, burst as many."""
CAMERA_RATE_PER_ROBOT = 100.0
"""`sensor/camera` queries per robot id and wall second: a frame costs a render."""
ACK_RATE_PER_ROBOT = 2000.0
"""Acks per robot id and wall second; a lockstep round takes about 1.4 ms at best."""
RATES = {"query": QUERY_RATE_PER_ROBOT, "camera": CAMERA_RATE_PER_ROBOT, "ack": ACK_RATE_PER_ROBOT}
TOKEN_AUDIT_S = 2.0
"""How often (wall seconds) the world looks up the robots' tokens (see `_audit_tokens`)."""
CAMERA_VIEW_FRAMES = 16
"""Latest camera frames kept per robot for `observe/camera/<id>` (never rendered for it)."""
CAMERA_VIEW_RATE = 30.0
"""`observe/camera/*` queries per wall second, all observers together."""
TICK_WALL_S = 0.05
"""In realtime, a robot's tick (time only) is sent at most this often in wall seconds."""
Tap = Callable[[str, dict[str, Any]], None]
"""An in-process observer (a recorder): called with ("truth" | "metrics" | "event", message)."""


@dataclass(frozen=True)
class WorldConfig:
    """Run-time settings of one world server (flags of `swarm-world`)."""

    mode: str = "lockstep"
    speed: float = 1.0
    straggler_timeout: float = 2.0
    max_skip: float = 0.25
    truth_hz: float = 5.0
    links_hz: float = 5.0
    checkpoint_path: str | None = None
    checkpoint_every: float | None = None
    remove_dead: bool = False
    remove_grace_s: float = 2.0
    snapshot_at_exit: str | None = None
    stop_after_sim: float | None = None
    start_paused: bool = False
    """Hold the clock at its start until an admin `resume`: robots can all register first."""
    out_dir: str = "."
    """Admin `checkpoint` and `snapshot` write only inside this directory (world/outdir.py)."""


class WorldServer:
    """Owns the simulation and answers every world key."""

    def __init__(self, sim: Simulation, keys: Keys, session: zenoh.Session, config: WorldConfig):
        self.sim, self.keys, self.session, self.config = sim, keys, session, config
        self.speed = config.speed
        self.instance = secrets.token_hex(8)
        """Names this run of the world in its clock messages and registration replies: a robot
        tells the world it registered with from one that went away (docs/protocol.md, Clock)."""
        self.seq = 0
        self.live_tokens: set[int] = set()
        self.stragglers: set[int] = set()
        self.straggler_events = 0
        self.rejections = Rejections(log)
        self.peer_log = LogLimiter(log)
        """Lines a peer can cause again and again (per robot id): rate-limited per peer."""
        self._acks: dict[int, float | None] = {}
        self._expected: set[int] = set()
        self._barrier = asyncio.Event()
        self._unpaused = asyncio.Event()
        self._pause_at: float | None = None
        """Admin `pause_at`: the clock stops exactly there (a harness injecting a fault at
        a simulated time, so that seeded lockstep runs with faults repeat too)."""
        if not config.start_paused:
            self._unpaused.set()
        self._stop = asyncio.Event()
        self._rate: dict[tuple[str, int], TokenBucket] = {}
        """Per (budget, robot id): checked before a payload is parsed (`_throttle`)."""
        self._recent_drops: list[float] = []
        self._hold_removal_until = 0.0
        self._removals: dict[int, asyncio.TimerHandle] = {}
        self._claims: dict[int, str] = {}
        """Per robot id, the `claim` of the process that last registered it (see register)."""
        self._last_ticks = -math.inf
        self._last_setting: tuple[bool, float] | None = None
        """(paused, speed) of the last realtime ticks: a change is sent at once."""
        self._next_truth = sim.t
        self._next_links = sim.t
        self._next_checkpoint = sim.t + (config.checkpoint_every or math.inf)
        self._rebase = True
        self._declared: list[Any] = []
        self._frames: dict[int, deque[tuple[float, np.ndarray]]] = {}
        self._frame_at: dict[int, float] = {}
        """Per robot, when its ack asked for a camera frame with a tick (docs/protocol.md,
        Tick): it is rendered at the first round at or after that time."""
        self._camera_view_rate = TokenBucket(CAMERA_VIEW_RATE, CAMERA_VIEW_RATE)
        self.taps: list[Tap] = []
        self.out_dir = OutDir(config.out_dir)

    # set-up ----------------------------------------------------------------------------------
    def declare(self, loop: asyncio.AbstractEventLoop) -> None:
        s, k = self.session, self.keys
        self._pub_clock = s.declare_publisher(k.clock, encoding=JSON)
        self._pub_truth = s.declare_publisher(k.truth, encoding=JSON)
        self._pub_metrics = s.declare_publisher(k.metrics, encoding=JSON)
        self._pub_links = s.declare_publisher(k.links, encoding=JSON)
        self._pub_events = s.declare_publisher(k.events, encoding=JSON)
        q = s.declare_queryable
        self._declared += [
            self._pub_clock,
            self._pub_truth,
            self._pub_metrics,
            self._pub_links,
            self._pub_events,
            q(
                f"{k.root}/robot/*/register",
                to_loop(loop, self._guarded("register", self._on_register)),
            ),
            q(f"{k.root}/robot/*/drive", to_loop(loop, self._guarded("drive", self._on_drive))),
            q(
                f"{k.root}/robot/*/sensor/*",
                to_loop(loop, self._guarded("sensor", self._on_sensor)),
            ),
            q(f"{k.root}/admin/*", to_loop(loop, self._guarded("admin", self._on_admin))),
            q(
                k.camera_view("*"),
                to_loop(loop, self._guarded("observe", self._on_camera_view)),
            ),
            s.declare_subscriber(f"{k.root}/robot/*/ack", to_loop(loop, self._on_ack)),
            s.liveliness().declare_subscriber(
                f"{k.root}/alive/*", to_loop(loop, self._on_token), history=True
            ),
            s.liveliness().declare_token(k.world_alive),
        ]

    def close(self) -> None:
        for handle in self._removals.values():
            handle.cancel()
        for entity in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        self._declared.clear()

    def stop(self) -> None:
        self._stop.set()
        self._barrier.set()

    # main loop -------------------------------------------------------------------------------
    async def run(self) -> None:
        self.declare(asyncio.get_running_loop())
        self.event("world_started", detail={"mode": self.config.mode, "t": self.sim.t})
        log.info(
            "world %r up: %s clock, %d cubes, arena %.2fx%.2f m",
            self.keys.world,
            self.config.mode,
            len(self.sim.arena.cubes),
            self.sim.scenario.width,
            self.sim.scenario.height,
        )
        audit = asyncio.ensure_future(self._audit_tokens())
        try:
            while not self._stop.is_set():
                if not self._unpaused.is_set():
                    self._publish_clock()
                    await self._wait_unpaused()
                    continue
                if self.config.mode == "lockstep":
                    await self._lockstep_round()
                else:
                    await self._realtime_slice()
                limit = self.config.stop_after_sim
                if limit is not None and self.sim.t >= limit:
                    log.info("simulated time limit %.1f s reached", limit)
                    break
        finally:
            audit.cancel()
            self._finish()

    async def _audit_tokens(self) -> None:
        """Task: add robot tokens that are live but that the subscriber never reported.

        A robot whose link heals after a partition must be able to reclaim its body, and
        that needs its token here; the token's PUT is not trusted to arrive twice.  Tokens
        are only added: a DELETE is never inferred from a lookup that may itself fail."""
        while True:
            await asyncio.sleep(TOKEN_AUDIT_S)
            with contextlib.suppress(zenoh.ZError):
                replies = await liveliness_get(
                    self.session, f"{self.keys.root}/alive/*", TOKEN_AUDIT_S
                )
                for reply in replies:
                    if reply.ok is None:
                        continue
                    with contextlib.suppress(PayloadError):
                        rid = protocol.robot_id_from_key(str(reply.ok.key_expr), "alive")
                        if rid not in self.live_tokens:
                            self.peer_log.warning(
                                f"lookup/{rid}", "robot %d: token found by lookup", rid
                            )
                            self.live_tokens.add(rid)

    async def _wait_unpaused(self) -> None:
        stop = asyncio.ensure_future(self._stop.wait())
        resume = asyncio.ensure_future(self._unpaused.wait())
        try:
            await asyncio.wait({stop, resume}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            stop.cancel()
            resume.cancel()
        self._rebase = True

    async def _lockstep_round(self) -> None:
        """One barrier round: publish the tick, wait for acks, skip to the earliest request."""
        self._new_tick()
        self._barrier.clear()
        self._publish_clock()
        if self._expected:
            try:
                async with asyncio.timeout(self.config.straggler_timeout):
                    await self._barrier.wait()
            except TimeoutError:
                late = self._expected - set(self._acks)
                self.stragglers |= late
                self.straggler_events += len(late)
                for rid in sorted(late):
                    self.event("straggler", rid, {"seq": self.seq})
                    self.peer_log.warning(
                        f"straggler/{rid}",
                        "lockstep: skipping straggler %d after %.1f s",
                        rid,
                        self.config.straggler_timeout,
                    )
        else:
            await asyncio.sleep(self.sim.dt / self.speed)
        if self._stop.is_set() or not self._unpaused.is_set():
            return  # a pause ends the round without advancing: no robot sees time move mid-tick
        if not self._expected:
            self._advance(1)  # an empty world keeps realtime pace, one step per dt / speed
            self._pause_if_due()
            return
        dt = self.sim.dt
        requests = [t for t in self._acks.values() if t is not None]
        target = min(requests) if requests else self.sim.t + self.config.max_skip
        if self._pause_at is not None:
            target = min(target, self._pause_at)
        target = min(max(target, self.sim.t + dt), self.sim.t + max(self.config.max_skip, dt))
        self._advance(max(1, math.ceil((target - self.sim.t) / dt - 1e-6)))
        self._pause_if_due()

    def _new_tick(self) -> None:
        self.seq += 1
        self._acks = {}
        self._expected = {
            rid
            for rid, rec in self.sim.robots.items()
            if rec.status == ALIVE and rid not in self.stragglers
        }

    def _pause_if_due(self) -> None:
        if self._pause_at is None or self.sim.t < self._pause_at - 1e-9:
            return
        self._pause_at = None
        self._unpaused.clear()
        self._barrier.set()
        if self.config.mode == "lockstep":
            # A tick of its own for the paused time (published by the main loop): robots
            # ack it once they are done with it, and `status` says when all have (quiescent),
            # so whoever paused can act on a swarm at rest.
            self._new_tick()
        self.event("paused_at", detail={"t": self.sim.t})

    async def _realtime_slice(self) -> None:
        now = time.monotonic()
        if self._rebase:
            self._wall0, self._sim0, self._rebase = now, self.sim.t, False
        target = self._sim0 + (now - self._wall0) * self.speed
        if target - self.sim.t > max(0.5, 0.5 * self.speed):
            log.warning(
                "realtime: world is %.2f s behind, dropping the backlog", target - self.sim.t
            )
            self._wall0, self._sim0 = now, self.sim.t
            target = self.sim.t
        steps = int((target - self.sim.t) / self.sim.dt + 1e-9)
        if self._pause_at is not None:
            steps = min(
                steps, max(0, math.ceil((self._pause_at - self.sim.t) / self.sim.dt - 1e-6))
            )
        if steps:
            self._advance(steps)
        self._pause_if_due()
        self._publish_clock()
        due = (self.sim.t + self.sim.dt - self._sim0) / self.speed + self._wall0
        await asyncio.sleep(max(0.005, due - time.monotonic()))

    def _advance(self, steps: int) -> None:
        for _ in range(steps):
            self.sim.step()
            self._periodic()

    def _periodic(self) -> None:
        t = self.sim.t
        if t >= self._next_truth - 1e-9:
            self._next_truth = t + 1.0 / self.config.truth_hz
            self._observe()
        if t >= self._next_links - 1e-9:
            self._next_links = t + 1.0 / self.config.links_hz
            if has_subscribers(self._pub_links):  # pairwise: only for a listener
                self._pub_links.put(dumps(self.links()))
        if t >= self._next_checkpoint - 1e-9 and self.config.checkpoint_path:
            self._next_checkpoint = t + (self.config.checkpoint_every or math.inf)
            checkpoint.save(self.sim, self.config.checkpoint_path)

    def _observe(self) -> None:
        watched = (
            has_subscribers(self._pub_truth),
            has_subscribers(self._pub_metrics),
        )
        if not (self.taps or any(watched)):
            return
        truth, metrics = self.sim.truth(), self.metrics()
        self._pub_truth.put(dumps(truth))
        self._pub_metrics.put(dumps(metrics))
        self._tap("truth", truth)
        self._tap("metrics", metrics)

    def _tap(self, kind: str, msg: dict[str, Any]) -> None:
        for tap in list(self.taps):
            try:
                tap(kind, msg)
            except Exception:  # a failing recorder (disk full) must not stop the world
                log.exception("observer tap failed; detaching it")
                self.taps.remove(tap)

    def _publish_clock(self) -> None:
        """The clock for observers, and each live robot its own tick (docs/protocol.md, Clock).

        In lockstep a robot's tick carries the state its SIR polls every round (drive state,
        PSDs, compass), taken now: a round then costs a robot one message from the world and
        its ack, instead of a query and reply more.  In realtime, ticks only set the time
        (at most TICK_WALL_S apart); sensors are queried."""
        paused = not self._unpaused.is_set()
        clock: dict[str, Any] = {
            "v": protocol.PROTOCOL_VERSION,
            "instance": self.instance,
            "t": self.sim.t,
            "seq": self.seq,
            "dt": self.sim.dt,
            "mode": self.config.mode,
            "speed": self.speed,
            "paused": paused,
            "wall": time.time(),
        }
        encoded = dumps(clock)
        self._pub_clock.put(encoded)
        lockstep = self.config.mode == "lockstep"
        if not lockstep:
            now, setting = time.monotonic(), (paused, self.speed)
            if now - self._last_ticks < TICK_WALL_S and setting == self._last_setting:
                return
            self._last_ticks, self._last_setting = now, setting
        # Every tick is the clock message, with `,"state":{...}` spliced in before its end.
        head = encoded[:-1]
        try:
            for rid, rec in self.sim.robots.items():
                if rec.status != ALIVE and rid not in self.live_tokens:
                    continue  # an inert body with a live token ticks: its robot revives it
                tick, frame = encoded, None
                if lockstep and rid in self._expected:
                    extra = [b',"state":', dumps(self._sensed_state(rid))]
                    if self._frame_at.get(rid, math.inf) <= self.sim.t + 1e-9:
                        del self._frame_at[rid]
                        frame = self._take_frame(rid)
                        extra += [b',"frame":', dumps(self._frame_meta(frame))]
                    tick = b"".join((head, *extra, b"}"))
                self.session.put(
                    self.keys.tick(rid),
                    tick,
                    encoding=JSON,
                    attachment=None if frame is None else frame.tobytes(),
                )
        except zenoh.ZError as exc:  # the session is closing: the world is stopping
            log.debug("ticks not sent: %s", exc)

    def _finish(self) -> None:
        self._observe()  # the final state, for observers and recorders
        if self.config.snapshot_at_exit:
            snapshot.write_png(self.sim.truth(), self.config.snapshot_at_exit)
        if self.config.checkpoint_path:
            checkpoint.save(self.sim, self.config.checkpoint_path)
        self.event("world_stopped")

    # observers -------------------------------------------------------------------------------
    def metrics(self) -> dict[str, Any]:
        stats = self.sim.cluster_stats()
        statuses = [r.status for r in self.sim.robots.values()]
        return {
            "t": self.sim.t,
            "seq": self.seq,
            "cubes": stats.cubes,
            "clusters": stats.clusters,
            "largest": stats.largest,
            "largest_fraction": stats.largest_fraction,
            "single_cluster": stats.single_cluster,
            "link_distance": self.sim.scenario.cube_size * self.sim.link_factor,
            "robots_alive": statuses.count(ALIVE),
            "robots_inert": statuses.count(INERT),
            "stragglers": sorted(self.stragglers),
            "straggler_events": self.straggler_events,
            "rejected": dict(self.rejections.counts),
            "rejected_total": self.rejections.total,
        }

    def links(self) -> dict[str, Any]:
        """Pairwise true distances of live robots: the radio channel model's input."""
        ids = sorted(rid for rid, r in self.sim.robots.items() if r.status == ALIVE)
        poses = [self.sim.arena.robot_pose(i) for i in ids]
        dist = [
            round(math.hypot(a.x - b.x, a.y - b.y), 3)
            for i, a in enumerate(poses)
            for b in poses[i + 1 :]
        ]
        return {"t": self.sim.t, "ids": ids, "d": dist}

    def event(
        self, name: str, robot_id: int | None = None, detail: dict[str, Any] | None = None
    ) -> None:
        msg: dict[str, Any] = {"event": name, "t": self.sim.t, "wall": time.time()}
        if robot_id is not None:
            msg["id"] = robot_id
        if detail:
            msg["detail"] = detail
        with contextlib.suppress(zenoh.ZError, AttributeError):
            self._pub_events.put(dumps(msg))
        self._tap("event", msg)

    # listeners -------------------------------------------------------------------------------
    def _guarded(
        self, listener: str, handler: Callable[[zenoh.Query], Any]
    ) -> Callable[[zenoh.Query], None]:
        """Run a query handler; any bad input becomes an error reply and a counted rejection."""

        def run(query: zenoh.Query) -> None:
            try:
                reply = handler(query)
                if isinstance(reply, tuple):
                    body, attachment = reply
                    query.reply(query.key_expr, body, attachment=attachment)
                else:
                    query.reply(query.key_expr, dumps(reply), encoding=JSON)
            except (PayloadError, AuthError, UnknownRobotError) as exc:
                self.rejections.reject(listener, f"{query.key_expr}: {exc}")
                query.reply_err(dumps({"error": type(exc).__name__, "message": str(exc)}))
            except WorldError as exc:
                query.reply_err(dumps({"error": type(exc).__name__, "message": str(exc)}))
            except Exception as exc:  # a peer must never crash the world
                self.peer_log.log(
                    logging.ERROR,
                    f"internal/{listener}",
                    "unexpected error on %s",
                    query.key_expr,
                    exc_info=True,
                )
                self.rejections.reject(listener, f"internal error: {exc}")
                with contextlib.suppress(zenoh.ZError):
                    query.reply_err(dumps({"error": "InternalError", "message": str(exc)}))
            finally:
                query.drop()

        return run

    def _payload(
        self, query: zenoh.Query, limit: int = protocol.MAX_COMMAND_BYTES
    ) -> dict[str, Any]:
        if query.payload is None:
            return {}
        return loads(query.payload.to_bytes(), limit)

    def _authorise(self, robot_id: int) -> None:
        """Who may send on `robot/<id>/...` is the router's access policy; here only the
        body's state is checked (the rate limit is `_throttle`, before parsing)."""
        rec = self.sim.record(robot_id)
        if rec.status == INERT:
            if robot_id not in self.live_tokens:
                raise AuthError(f"robot {robot_id} has no liveliness token; its body is inert")
            self._revive(robot_id, "robot_revived")

    def _throttle(self, budget: str, robot_id: int) -> None:
        """Spend one of robot `robot_id`'s `budget` ("query", "camera", "ack") before the
        payload is even parsed: a flood costs the world a key split per message, no JSON.
        The id comes from the key, and access control lets only robot N use its keys."""
        bucket = self._rate.get((budget, robot_id))
        if bucket is None:
            rate = RATES[budget]
            bucket = self._rate[(budget, robot_id)] = TokenBucket(rate, rate)
        if not bucket.allow():
            raise PayloadError(f"robot {robot_id} exceeds {RATES[budget]:.0f} {budget}/s")

    def _revive(self, robot_id: int, event: str) -> None:
        self.sim.spawn(robot_id)
        self.stragglers.discard(robot_id)
        handle = self._removals.pop(robot_id, None)
        if handle:
            handle.cancel()
        self.event(event, robot_id)
        self.peer_log.log(
            logging.INFO, f"revive/{robot_id}", "robot %d: %s", robot_id, event.replace("_", " ")
        )

    def _on_register(self, query: zenoh.Query) -> dict[str, Any]:
        rid = protocol.robot_id_from_key(str(query.key_expr), "robot")
        msg = self._payload(query)
        claim = get_str(msg, "claim", max_len=128, default="")
        pose = Pose(*get_pose(msg, "pose", bound=100.0)) if msg.get("pose") is not None else None
        if pose is not None and not (
            0 < pose.x < self.sim.scenario.width and 0 < pose.y < self.sim.scenario.height
        ):
            raise PayloadError(f"requested pose {pose.as_list()} is outside the arena")
        if pose is not None and rid not in self.sim.robots:  # only a new body takes the pose
            blocker = self.sim.overlap(pose)
            if blocker is not None:
                raise PayloadError(f"requested pose {pose.as_list()} overlaps {blocker}")
        if rid not in self.live_tokens:
            raise AuthError(f"robot {rid} has no liveliness token at {self.keys.alive(rid)}")
        rec = self.sim.robots.get(rid)
        if rec is not None:
            # A live body is re-registered only by the process that holds it (its
            # registration reply was lost); `claim` tells that process from a second one
            # started with the same id.  An inert body is the id's again.
            if rec.status == ALIVE and not (len(claim) >= 16 and claim == self._claims.get(rid)):
                raise AuthError(f"robot id {rid} is live in another process")
            self._revive(rid, "robot_reclaimed")
        else:
            rec = self.sim.spawn(rid, pose)
            self.event("robot_joined", rid)
            log.info("robot %d joined at %s", rid, self.sim.arena.robot_pose(rid).as_list())
        self._claims[rid] = claim
        m = self.sim.model
        return {
            "ok": True,
            "id": rid,
            "instance": self.instance,
            "max_skip": self.config.max_skip,
            "t": self.sim.t,
            "dt": self.sim.dt,
            "mode": self.config.mode,
            "odometry": list(self.sim.odometry(rid)),
            "model": {
                "radius": m.radius_m,
                "psd_max": m.psd.max_range_m,
                "psd_angles_deg": list(m.psd.angles_deg),
                "camera": [m.camera.height, m.camera.width],
            },
        }

    def _on_drive(self, query: zenoh.Query) -> dict[str, Any]:
        rid = protocol.robot_id_from_key(str(query.key_expr), "robot")
        self._throttle("query", rid)
        self._authorise(rid)
        msg = self._payload(query)
        c = self.sim.record(rid).controller
        cmd = get_str(
            msg, "cmd", choices=("speed", "straight", "turn", "curve", "stop", "state", "set_pose")
        )
        big = 1e3
        if cmd == "speed":
            c.set_speed(get_float(msg, "v", lo=-big, hi=big), get_float(msg, "w", lo=-big, hi=big))
        elif cmd == "straight":
            c.straight(
                get_float(msg, "distance", lo=-big, hi=big), get_float(msg, "speed", lo=0, hi=big)
            )
        elif cmd == "turn":
            c.turn(get_float(msg, "angle", lo=-big, hi=big), get_float(msg, "speed", lo=0, hi=big))
        elif cmd == "curve":
            c.curve(
                get_float(msg, "distance", lo=-big, hi=big),
                get_float(msg, "angle", lo=-big, hi=big),
                get_float(msg, "speed", lo=0, hi=big),
            )
        elif cmd == "stop":
            c.stop()
        elif cmd == "set_pose":
            self.sim.set_odometry(rid, *get_pose(msg, "pose", bound=big))
        return self._drive_state(rid)

    def _drive_state(self, rid: int) -> dict[str, Any]:
        c = self.sim.record(rid).controller
        return {
            "t": self.sim.t,
            "done": c.done,
            "remaining": c.remaining,
            "stalled": c.stalled,
            "pose": list(self.sim.odometry(rid)),
            "v": c.v_cmd,
            "w": c.w_cmd,
        }

    def _on_sensor(self, query: zenoh.Query) -> dict[str, Any] | tuple[bytes, bytes]:
        key = str(query.key_expr)
        rid = protocol.robot_id_from_key(key, "robot")
        name = key.rsplit("/", 1)[-1]
        if name not in protocol.SENSORS:
            raise PayloadError(f"unknown sensor {name!r}; sensors are {list(protocol.SENSORS)}")
        self._throttle("camera" if name == "camera" else "query", rid)
        self._authorise(rid)
        self._payload(query)  # no fields, but malformed input is still refused
        t = self.sim.t
        if name == "camera":
            frame = self._take_frame(rid)
            return frame.tobytes(), dumps(self._frame_meta(frame))
        if name == "psd":
            front, left, right = self.sim.psd(rid)
            return {"t": t, "front": front, "left": left, "right": right}
        if name == "odometry":
            x, y, th = self.sim.odometry(rid)
            return {"t": t, "x": x, "y": y, "theta": th}
        if name == "stall":
            return {"t": t, "stalled": self.sim.record(rid).controller.stalled}
        if name == "compass":
            return {"t": t, "heading": self.sim.compass(rid)}
        return self._sensed_state(rid)

    def _take_frame(self, rid: int) -> np.ndarray:
        """Render robot `rid`'s camera now, and keep the frame for `observe/camera`."""
        frame = self.sim.camera_frame(rid)
        self._frames.setdefault(rid, deque(maxlen=CAMERA_VIEW_FRAMES)).append((self.sim.t, frame))
        return frame

    def _frame_meta(self, frame: np.ndarray) -> dict[str, Any]:
        return {"t": self.sim.t, "shape": list(frame.shape), "dtype": "uint8", "format": "rgb"}

    def _sensed_state(self, rid: int) -> dict[str, Any]:
        """Sensor `state`: the drive state, the PSDs and the compass in one reading."""
        front, left, right = self.sim.psd(rid)
        state = self._drive_state(rid)
        state["psd"] = {"front": front, "left": left, "right": right}
        state["compass"] = self.sim.compass(rid)
        return state

    def _on_camera_view(self, query: zenoh.Query) -> tuple[bytes, bytes]:
        """Observers only: a frame this robot's camera already took (the one at `t` if still
        kept, else the latest), so a viewer shows what SIR saw at no rendering cost."""
        rid = protocol.robot_id_from_key(str(query.key_expr), "camera")
        msg = self._payload(query, 256)
        if not self._camera_view_rate.allow():
            raise PayloadError(f"observe/camera exceeds {CAMERA_VIEW_RATE:.0f} queries/s")
        frames = self._frames.get(rid)
        if rid not in self.sim.robots or not frames:
            raise WorldError(f"robot {rid} has no camera frame yet")
        wanted = get_float(msg, "t", lo=0.0, hi=1e12) if msg.get("t") is not None else None
        t, frame = next(((ft, f) for ft, f in frames if ft == wanted), frames[-1])
        meta = {"t": t, "id": rid, "shape": list(frame.shape), "dtype": "uint8", "format": "rgb"}
        return frame.tobytes(), dumps(meta)

    def _on_ack(self, sample: zenoh.Sample) -> None:
        try:
            rid = protocol.robot_id_from_key(str(sample.key_expr), "robot")
            self._throttle("ack", rid)
            msg = loads(sample.payload.to_bytes())
            self.sim.record(rid)
            seq = protocol.get_int(msg, "seq", lo=0, hi=2**62)
            nxt = msg.get("next_t")
            next_t = None if nxt is None else get_float(msg, "next_t", lo=0.0, hi=1e12)
            frame = msg.get("frame_at")
            frame_at = None if frame is None else get_float(msg, "frame_at", lo=0.0, hi=1e12)
        except (PayloadError, AuthError, UnknownRobotError) as exc:
            self.rejections.reject("ack", str(exc))
            return
        if frame_at is not None:
            self._frame_at[rid] = min(frame_at, self._frame_at.get(rid, math.inf))
        if rid in self.stragglers and seq == self.seq:  # a stale ack proves nothing
            self.stragglers.discard(rid)
            self.event("straggler_rejoined", rid, {"seq": seq})
        if seq == self.seq and rid in self._expected:
            self._acks[rid] = next_t
            if self._expected <= self._acks.keys():
                self._barrier.set()

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            rid = protocol.robot_id_from_key(str(sample.key_expr), "alive")
        except PayloadError as exc:
            self.rejections.reject("liveliness", str(exc))
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self.live_tokens.add(rid)
            return
        self.live_tokens.discard(rid)
        rec = self.sim.robots.get(rid)
        if rec is None or rec.status != ALIVE:
            return
        self.sim.make_inert(rid)
        self._expected.discard(rid)
        if self._expected <= self._acks.keys():
            self._barrier.set()
        self.event("robot_dead", rid, {"pose": self.sim.arena.robot_pose(rid).as_list()})
        self.peer_log.warning(f"dead/{rid}", "robot %d: liveliness token gone, body inert", rid)
        self._note_drop(rid)

    def _note_drop(self, rid: int) -> None:
        """Many tokens gone at once is a router or network event, not a mass death."""
        now = time.monotonic()
        self._recent_drops = [t for t in self._recent_drops if now - t < MASS_DROP_WINDOW_S] + [now]
        alive_before = len(self._recent_drops) + sum(
            r.status == ALIVE for r in self.sim.robots.values()
        )
        if len(self._recent_drops) >= 2 and len(self._recent_drops) * 2 >= alive_before:
            if now >= self._hold_removal_until:
                self.event("connectivity_loss", detail={"tokens_lost": len(self._recent_drops)})
                log.warning(
                    "%d liveliness tokens lost at once: treating it as a network event",
                    len(self._recent_drops),
                )
            self._hold_removal_until = now + MASS_DROP_HOLD_S
        if self.config.remove_dead:
            self._schedule_removal(rid)

    def _schedule_removal(self, rid: int) -> None:
        loop = asyncio.get_running_loop()
        delay = max(self.config.remove_grace_s, self._hold_removal_until - time.monotonic())

        def remove() -> None:
            self._removals.pop(rid, None)
            rec = self.sim.robots.get(rid)
            if rec is None or rec.status == ALIVE:
                return
            if time.monotonic() < self._hold_removal_until:
                self._schedule_removal(rid)
                return
            self.sim.remove(rid)
            self._frames.pop(rid, None)
            self.event("robot_removed", rid)

        old = self._removals.pop(rid, None)
        if old:
            old.cancel()
        self._removals[rid] = loop.call_later(delay, remove)

    # admin -----------------------------------------------------------------------------------
    def _on_admin(self, query: zenoh.Query) -> dict[str, Any]:
        op = str(query.key_expr).rsplit("/", 1)[-1]
        if op not in protocol.ADMIN_OPS:
            raise PayloadError(
                f"unknown admin operation {op!r}; operations are {list(protocol.ADMIN_OPS)}"
            )
        msg = self._payload(query, protocol.MAX_ADMIN_BYTES)
        if op == "status":
            return self.status()
        sim = self.sim
        if op == "reset":
            seed = protocol.get_int(msg, "seed", lo=0, hi=2**32 - 1)
            count = protocol.get_int(msg, "cubes", lo=0, hi=2000, default=len(sim.arena.cubes))
            fresh = scenario.generate(
                sim.scenario.width, sim.scenario.height, count, seed, sim.scenario.cube_size
            )
            sim.reset_cubes(fresh.cubes)
        elif op == "add_cubes":
            poses = msg.get("poses")
            if not isinstance(poses, list) or len(poses) > 1000:
                raise PayloadError("add_cubes needs 'poses': a list of at most 1000 [x, y, theta]")
            new = [Pose(*get_pose({"p": p}, "p", bound=100.0)) for p in poses]
            outside = [
                p
                for p in new
                if not (0 < p.x < sim.scenario.width and 0 < p.y < sim.scenario.height)
            ]
            if outside:  # validated before anything is added: a bad request changes nothing
                raise PayloadError(f"cube pose {outside[0].as_list()} is outside the arena")
            for pose in new:
                sim.arena.add_cube(pose)
        elif op == "remove_cubes":
            indices = msg.get("indices")
            if not isinstance(indices, list) or not all(
                isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(sim.arena.cubes)
                for i in indices
            ):
                raise PayloadError(f"remove_cubes needs 'indices' in 0..{len(sim.arena.cubes) - 1}")
            for i in sorted(set(indices), reverse=True):
                sim.arena.remove_cube(i)
        elif op == "checkpoint":
            if msg.get("path") is None and self.config.checkpoint_path:
                # The operator's own --checkpoint FILE, as the periodic checkpoints write it.
                saved = checkpoint.save(sim, self.config.checkpoint_path)
            elif msg.get("path") is None:
                raise PayloadError("no checkpoint path given and none configured")
            else:
                saved = self._write_out(msg, checkpoint.encode(sim), 0o600)
            return {"ok": True, "path": str(saved), "t": sim.t}
        elif op == "pause":
            self._unpaused.clear()
            self._barrier.set()
        elif op == "pause_at":
            self._pause_at = get_float(msg, "t", lo=0.0, hi=1e12)
            self._pause_if_due()
        elif op == "resume":
            self._unpaused.set()
        elif op == "speed":
            self.speed = get_float(msg, "speed", lo=0.01, hi=1000.0)
            self._rebase = True
        elif op == "snapshot":
            if msg.get("path") is None:
                raise PayloadError("missing field 'path'")
            saved = self._write_out(msg, snapshot.encode_png(sim.truth()), 0o644)
            return {"ok": True, "path": str(saved), "t": sim.t}
        self.event(f"admin_{op}")
        return {"ok": True, **self.status()}

    def _write_out(self, msg: dict[str, Any], data: bytes, mode: int) -> Path:
        """An admin-named file, confined to `--out-dir` (world/outdir.py)."""
        path = msg.get("path")
        if not isinstance(path, str):
            raise PayloadError("field 'path' must be a string")
        overwrite = msg.get("overwrite", False)
        if not isinstance(overwrite, bool):
            raise PayloadError("field 'overwrite' must be true or false")
        return self.out_dir.write(path, data, overwrite=overwrite, mode=mode)

    def status(self) -> dict[str, Any]:
        return {
            "t": self.sim.t,
            "seq": self.seq,
            "mode": self.config.mode,
            "speed": self.speed,
            "paused": not self._unpaused.is_set(),
            "quiescent": self._expected <= self._acks.keys(),
            "cubes": len(self.sim.arena.cubes),
            "robots": [
                {"id": rid, "status": r.status, "token": rid in self.live_tokens}
                for rid, r in sorted(self.sim.robots.items())
            ],
            "rejected_total": self.rejections.total,
        }
