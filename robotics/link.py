"""The robot's connection to the world: registration, authenticated requests, availability.

Every device talks to the world through one `WorldLink`.  It counts requests in flight,
which the Timer needs to tell, in lockstep, when the robot has finished its tick; and it
tracks the world's liveliness token, so devices fail fast with `WorldUnavailable` while
the world is gone and the robot re-registers (reclaiming its body) when it returns.
"""

from __future__ import annotations

import asyncio
import contextlib
import contextvars
import json
import logging
import math
import secrets
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import zenoh

from robotics.errors import IdInUse, RegistrationError, WorldUnavailable
from robotics.sensed import DriveFields, Sensed, parse_sensed
from world.errors import PayloadError
from world.guard import Rejections
from world.net import liveliness_get, query, to_loop
from world.protocol import Keys, dumps, get_float, get_str, loads

log = logging.getLogger("swarm.robot")
REQUEST_TIMEOUT_S = 3.0
REGISTER_RETRY_S = 0.2
TOKEN_POLL_S = 1.0
"""While the world seems gone, how often (wall seconds) its token is also looked up."""
NO_ANSWER = "NoAnswer"
"""`_error`'s name for an error reply that did not come from the world (a Zenoh timeout)."""


@dataclass(frozen=True)
class Reply:
    """A decoded world reply: JSON body or raw bytes with a JSON attachment (camera)."""

    data: dict[str, Any]
    raw: bytes = b""


class WorldLink:
    """Authenticated request/response with the world for one robot id."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        robot_id: int,
        start_pose: tuple[float, float, float] | None = None,
    ) -> None:
        self.session, self.keys, self.robot_id = session, keys, robot_id
        self.start_pose = start_pose
        self.instance = ""
        """The run of the world this robot registered with (the reply's `instance`)."""
        self.claim = secrets.token_hex(16)
        """Sent with every registration: lets the world tell this process asking again
        (its reply was lost) from a second process started with the same id.  It is no
        credential: who may register the id is the router's access policy."""
        self.mode = "unknown"
        self.max_skip = math.inf
        """The furthest the world's lockstep clock moves in one round (`--max-skip`)."""
        self.world_up = asyncio.Event()
        self.registered = asyncio.Event()
        self.in_flight = 0
        self._one_at_a_time = asyncio.Lock()
        """Requests go to the world strictly one after another, in the order they were made:
        the world then sees one robot's requests of a tick in the same order on every run,
        whatever the network does to their replies, so a seeded lockstep run repeats itself."""
        self.idle = asyncio.Event()
        self.idle.set()
        self._token: zenoh.LivelinessToken | None = None
        self._world_sub: zenoh.Subscriber | None = None
        self._reregister: asyncio.Event = asyncio.Event()
        self.outages = 0
        """How many times the world went away; a behaviour's commands do not survive one."""
        self._scope: contextvars.ContextVar[int | None] = contextvars.ContextVar(
            f"outages_at_behaviour_start_{robot_id}", default=None
        )
        self._sensed: tuple[str, Sensed | None, Any] | None = None
        """The reading that came with the current lockstep tick: the world run it is of, the
        reading once parsed, and the tick's raw `state` until then."""
        self._rejections = Rejections(log)
        self._frame: tuple[str, Reply] | None = None
        """The camera frame that came with the current lockstep tick, and its world run."""
        self.frame_at: float | None = None
        """When the Camera next wants a frame sent with a tick; the next ack asks for it."""

    # lifecycle ---------------------------------------------------------------------------------
    async def ensure_id_free(self) -> None:
        replies = await liveliness_get(self.session, self.keys.alive(self.robot_id), timeout=1.0)
        if any(r.ok is not None for r in replies):
            raise IdInUse(
                f"robot id {self.robot_id} is already live on this network "
                f"(liveliness token {self.keys.alive(self.robot_id)})"
            )

    def declare(self) -> None:
        """Announce this robot (liveliness token) and watch the world's token."""
        loop = asyncio.get_running_loop()
        self._token = self.session.liveliness().declare_token(self.keys.alive(self.robot_id))
        self._world_sub = self.session.liveliness().declare_subscriber(
            self.keys.world_alive, to_loop(loop, self._on_world_token), history=True
        )

    def _on_world_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            if not self.world_up.is_set():
                log.info("robot %d: world is up", self.robot_id)
            self.world_up.set()
            self._reregister.set()
        else:
            log.warning("robot %d: world went away; pausing until it is back", self.robot_id)
            self.outages += 1
            self.world_up.clear()
            self.registered.clear()

    def close(self) -> None:
        for entity in (self._world_sub, self._token):
            if entity is not None:
                with contextlib.suppress(zenoh.ZError):
                    entity.undeclare()
        self._world_sub = self._token = None

    async def keep_registered(self) -> None:
        """Task: (re-)register whenever the world (re)appears; runs for the robot's life.

        While the world seems gone its token is also looked up now and then, rather than
        only awaited on the subscriber: a robot must not stay cut off for ever should a
        healed link fail to deliver the token's PUT again."""
        while True:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(TOKEN_POLL_S):
                    await self._reregister.wait()
            if not self._reregister.is_set():
                if self.world_up.is_set() or not await self._world_token_found():
                    continue
                log.warning("robot %d: world token found by lookup", self.robot_id)
                self.world_up.set()
            self._reregister.clear()
            await self.register()

    async def _world_token_found(self) -> bool:
        with contextlib.suppress(zenoh.ZError):
            replies = await liveliness_get(self.session, self.keys.world_alive, TOKEN_POLL_S)
            return any(reply.ok is not None for reply in replies)
        return False

    async def register(self) -> None:
        """Get (or reclaim) a body; retries while the world has not seen our token."""
        msg: dict[str, Any] = {"claim": self.claim}
        if self.start_pose is not None and not self.instance:
            msg["pose"] = list(self.start_pose)
        while True:
            await self.world_up.wait()
            replies = await self._raw(self.keys.register(self.robot_id), dumps(msg))
            if not replies:  # no route to the world's queryable yet
                await asyncio.sleep(REGISTER_RETRY_S)
                continue
            reply = replies[0]
            if reply.ok is not None:
                try:
                    data = loads(reply.ok.payload.to_bytes())
                    mode = get_str(data, "mode", choices=("lockstep", "realtime"))
                    instance = get_str(data, "instance", max_len=64)
                    max_skip = get_float(data, "max_skip", lo=0.0, hi=1e6, default=math.inf)
                except PayloadError as exc:
                    log.warning("robot %d: bad registration reply: %s", self.robot_id, exc)
                    await asyncio.sleep(REGISTER_RETRY_S)
                    continue
                self.mode, self.instance, self.max_skip = mode, instance, max_skip
                self.registered.set()
                log.info("robot %d: registered with the world (%s clock)", self.robot_id, self.mode)
                return
            err = _error(reply)
            if err.get("error") == NO_ANSWER:  # the world is too busy or gone: try again
                await asyncio.sleep(REGISTER_RETRY_S)
                continue
            if "live in another process" in err.get("message", ""):
                raise IdInUse(err["message"])
            if err.get("error") != "AuthError":
                raise RegistrationError(err.get("message", "registration refused"))
            await asyncio.sleep(REGISTER_RETRY_S)  # the world has not seen our token yet

    @contextlib.contextmanager
    def behaviour_scope(self) -> Iterator[None]:
        """Run one behaviour in this scope (the Commander does): if the world goes away
        meanwhile, its next request raises WorldUnavailable, even after the body is back.

        A resumed world holds the body stopped, so a behaviour that slept through the outage
        would otherwise carry on as if its last motion command still ran."""
        token = self._scope.set(self.outages)
        try:
            yield
        finally:
            self._scope.reset(token)

    # this round's reading ---------------------------------------------------------------------
    def on_tick(self, instance: str, state: Any, frame: Reply | None = None) -> None:
        """The Timer hands over each tick's raw `state` and camera frame (None: the tick
        brought none, which ends the last one).  The state is parsed when a device first
        reads it: a robot whose behaviours do not sense in a round does not pay for it."""
        self._sensed = None if state is None else (instance, None, state)
        self._frame = None if frame is None else (instance, frame)

    def tick_frame(self) -> Reply | None:
        """The camera frame of this lockstep round, or None when the Camera must query.

        Raises WorldUnavailable as a request would."""
        self._check_available()
        if self._frame is None or self._frame[0] != self.instance:
            return None
        return self._frame[1]

    def sensed(self) -> Sensed | None:
        """The reading of this lockstep round, or None when a device must query the world.

        Raises WorldUnavailable as a request would, so a device that reads it still notices
        that the world has gone."""
        self._check_available()
        return self._parsed()

    def note_drive(self, drive: DriveFields) -> None:
        """A drive reply of this round replaces the round's drive state (a command changed it)."""
        sensed = self._parsed()
        if sensed is not None and sensed.t == drive.t:
            self._sensed = (self.instance, sensed.with_drive(drive), None)

    def _parsed(self) -> Sensed | None:
        if self._sensed is None or self._sensed[0] != self.instance:
            return None
        instance, sensed, raw = self._sensed
        if sensed is None:
            try:
                sensed = parse_sensed(raw)
            except PayloadError as exc:
                self._rejections.reject("tick state", str(exc))
                self._sensed = None
                return None
            self._sensed = (instance, sensed, None)
        return sensed

    # requests ----------------------------------------------------------------------------------
    def _check_available(self) -> None:
        if not self.world_up.is_set() or not self.registered.is_set():
            raise WorldUnavailable("the world server is not available")
        since = self._scope.get()
        if since is not None and since != self.outages:
            raise WorldUnavailable("the world went away during this behaviour; it starts over")

    async def request(self, key: str, fields: dict[str, Any] | None = None) -> Reply:
        """A query on one of our keys; raises WorldUnavailable if the world is gone or silent."""
        self._check_available()
        payload = dumps(fields or {})
        replies = await self._raw(key, payload)
        if not replies:
            raise WorldUnavailable(f"no reply from the world on {key}")
        reply = replies[0]
        if reply.ok is None:
            err = _error(reply)
            if err.get("error") == NO_ANSWER:
                raise WorldUnavailable(f"no answer from the world on {key}: {err['message']}")
            if err.get("error") == "AuthError":
                self.registered.clear()
                self._reregister.set()
                raise WorldUnavailable(f"world refused {key}: {err.get('message')}")
            raise RegistrationError(f"world refused {key}: {err.get('message')}")
        sample = reply.ok
        if sample.attachment is not None:
            return Reply(json.loads(sample.attachment.to_bytes()), sample.payload.to_bytes())
        return Reply(json.loads(sample.payload.to_bytes()))

    async def _raw(self, key: str, payload: bytes) -> list[zenoh.Reply]:
        self.in_flight += 1
        self.idle.clear()
        try:
            async with self._one_at_a_time:
                return await query(self.session, key, payload, timeout=REQUEST_TIMEOUT_S)
        finally:
            self.in_flight -= 1
            if self.in_flight == 0:
                self.idle.set()


def _error(reply: zenoh.Reply) -> dict[str, Any]:
    if reply.err is None:
        return {"message": "empty error reply"}
    raw = reply.err.payload.to_bytes()
    try:
        data = json.loads(raw)
    except ValueError:
        # Not the world's (its errors are JSON): Zenoh itself answers "Timeout" when no
        # reply came within the query timeout, e.g. from a world swamped by a large swarm.
        return {"error": NO_ANSWER, "message": raw[:200].decode("utf-8", "replace")}
    return data if isinstance(data, dict) else {"message": str(data)}
