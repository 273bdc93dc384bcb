"""Radio (thesis 5.3): robot to robot over Zenoh pub/sub, never through the world.

A message goes to one id or to all, carries the sender id and a protocol version, and
is bounded in size.  The receiving side models the channel: seeded loss, a latency in
simulated time, and a range judged from the true distances the world publishes on
`radio/links`, never from what the sender claims.  Malformed or foreign messages are
dropped and counted; they never reach a behaviour.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import logging
import math
from collections import Counter, deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import zenoh

from robotics.errors import MessageTooLarge
from robotics.timer import Timer
from world.argtypes import fraction, non_negative
from world.errors import PayloadError
from world.net import to_loop
from world.protocol import (
    MAX_RADIO_BYTES,
    Keys,
    dumps,
    get_float,
    get_int,
    loads,
    robot_id_from_key,
)

log = logging.getLogger("swarm.robot")
RADIO_VERSION = 1
INBOX_LIMIT = 256


@dataclass(frozen=True)
class RadioConfig:
    loss: float = 0.0
    """Probability that a message is lost, per receiver."""
    latency_s: float = 0.0
    """Simulated seconds from send to delivery."""
    range_m: float = math.inf
    """Metres within which a message is delivered, judged from the world's true distances;
    unlimited by default, so thesis N112's local action needs a range set
    (docs/decisions.md, "The radio range is unlimited by default")."""
    seed: int = 0


def add_radio_arguments(group: Any) -> None:
    """The channel-model flags of `RadioConfig`, shared by swarm-robot and swarm-demo."""
    group.add_argument(
        "--radio-loss", type=fraction, default=0.0, help="message loss probability (0..1)"
    )
    group.add_argument(
        "--radio-latency", type=non_negative, default=0.0, help="latency in simulated seconds"
    )
    group.add_argument(
        "--radio-range",
        type=non_negative,
        default=math.inf,
        help="range in metres (default unlimited)",
    )


def radio_flags(args: Any) -> list[str]:
    """The flags of `add_radio_arguments` again, to pass parsed values on to a robot."""
    return [
        "--radio-loss",
        str(args.radio_loss),
        "--radio-latency",
        str(args.radio_latency),
        "--radio-range",
        str(args.radio_range),
    ]


@dataclass(frozen=True)
class Message:
    sender: int
    body: dict[str, Any]
    t_sent: float
    broadcast: bool


class Radio:
    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        robot_id: int,
        timer: Timer,
        config: RadioConfig = RadioConfig(),
    ) -> None:
        if not 0.0 <= config.loss <= 1.0 or config.latency_s < 0 or config.range_m <= 0:
            raise ValueError(f"bad radio settings {config}")
        self.session, self.keys, self.id, self.timer, self.config = (
            session,
            keys,
            robot_id,
            timer,
            config,
        )
        self.stats: Counter[str] = Counter()
        self._rng = np.random.default_rng(np.random.SeedSequence([config.seed, robot_id, 0x4AD10]))
        self._seq = itertools.count(1)
        self._inbox: deque[Message] = deque()
        self._pending: list[tuple[float, int, Message]] = []
        self._order = itertools.count()
        self._arrived = asyncio.Event()
        self._distances: dict[tuple[int, int], float] = {}
        self._declared: list[Any] = []

    def set_loss(self, loss: float) -> None:
        """Change the channel's loss while running: an operator's burst of interference."""
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f"radio loss must be in [0, 1], not {loss}")
        self.config = replace(self.config, loss=loss)

    def declare(self) -> None:
        loop = asyncio.get_running_loop()
        s = self.session
        self._declared = [
            s.declare_subscriber(self.keys.radio_inbox(self.id), to_loop(loop, self._on_message)),
            s.declare_subscriber(self.keys.radio_inbox("all"), to_loop(loop, self._on_message)),
        ]
        if math.isfinite(self.config.range_m):
            self._declared.append(
                s.declare_subscriber(self.keys.links, to_loop(loop, self._on_links))
            )

    def close(self) -> None:
        for entity in self._declared:
            entity.undeclare()
        self._declared.clear()

    # sending -----------------------------------------------------------------------------------
    def send(self, to: int, body: dict[str, Any]) -> None:
        self._put(str(to), body)

    def broadcast(self, body: dict[str, Any]) -> None:
        self._put("all", body)

    def _put(self, to: str, body: dict[str, Any]) -> None:
        payload = dumps(
            {
                "v": RADIO_VERSION,
                "from": self.id,
                "seq": next(self._seq),
                "t": self.timer.now(),
                "body": body,
            }
        )
        if len(payload) > MAX_RADIO_BYTES:
            raise MessageTooLarge(
                f"radio message of {len(payload)} bytes exceeds the {MAX_RADIO_BYTES}-byte limit"
            )
        self.session.put(self.keys.radio(to, self.id), payload)
        self.stats["sent"] += 1
        # In lockstep, the world must not skip past this message's delivery (protocol.md).
        self.timer.hold(self.timer.now() + max(self.config.latency_s, self.timer.dt))

    # receiving ---------------------------------------------------------------------------------
    async def receive(self, timeout: float | None = None) -> Message | None:
        """The next message, or None after `timeout` simulated seconds (None: wait forever)."""
        deadline = math.inf if timeout is None else self.timer.now() + timeout
        while True:
            self._promote()
            if self._inbox:
                return self._inbox.popleft()
            now = self.timer.now()
            wake = min(deadline, self._pending[0][0] if self._pending else math.inf)
            if now >= deadline:
                return None
            self._arrived.clear()
            if math.isinf(wake):
                await self._arrived.wait()
                continue
            with contextlib.suppress(TimeoutError):
                await self.timer.wait_for(self._arrived.wait(), wake - now)

    def pending(self) -> int:
        self._promote()
        return len(self._inbox)

    def _promote(self) -> None:
        now = self.timer.now()
        while self._pending and self._pending[0][0] <= now + 1e-9:
            self._inbox.append(heapq.heappop(self._pending)[2])

    def _on_message(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            sender = robot_id_from_key(key, "from")
            msg = loads(sample.payload.to_bytes(), MAX_RADIO_BYTES)
            if msg.get("v") != RADIO_VERSION:
                self.stats["foreign"] += 1
                return
            if get_int(msg, "from", lo=0, hi=10**6) != sender:
                raise PayloadError(f"sender {msg.get('from')!r} does not match key {key}")
            t_sent = get_float(msg, "t", lo=0.0, hi=1e12)
            body = msg.get("body")
            if not isinstance(body, dict):
                raise PayloadError("radio body must be a JSON object")
        except PayloadError as exc:
            self.stats["malformed"] += 1
            log.debug("robot %d: dropped radio message on %s: %s", self.id, key, exc)
            return
        if sender == self.id:
            return
        if not self._in_range(sender):
            self.stats["out_of_range"] += 1
            return
        if self.config.loss > 0 and self._rng.random() < self.config.loss:
            self.stats["lost"] += 1
            return
        if len(self._inbox) + len(self._pending) >= INBOX_LIMIT:
            self.stats["overflow"] += 1
            return
        self.stats["received"] += 1
        message = Message(sender, body, t_sent, key.split("/")[-3] == "all")
        now = self.timer.now()
        deliver_at = max(now, min(t_sent, now) + self.config.latency_s)
        heapq.heappush(self._pending, (deliver_at, next(self._order), message))
        if self.config.latency_s > 0:
            self.timer.hold(deliver_at)
        self._arrived.set()

    def _in_range(self, sender: int) -> bool:
        if math.isinf(self.config.range_m):
            return True
        d = self._distances.get((min(sender, self.id), max(sender, self.id)))
        return d is not None and d <= self.config.range_m

    def _on_links(self, sample: zenoh.Sample) -> None:
        try:
            msg = loads(sample.payload.to_bytes(), 1 << 20)
            ids, dist = msg["ids"], msg["d"]
            n = len(ids)
            if len(dist) != n * (n - 1) // 2:
                raise PayloadError("links: distance list does not match the ids")
            table: dict[tuple[int, int], float] = {}
            k = 0
            for i in range(n):
                for j in range(i + 1, n):
                    a, b = int(ids[i]), int(ids[j])
                    table[(min(a, b), max(a, b))] = float(dist[k])
                    k += 1
        except (PayloadError, KeyError, TypeError, ValueError) as exc:
            self.stats["bad_links"] += 1
            log.debug("robot %d: bad links message: %s", self.id, exc)
            return
        self._distances = table
