"""`swarm-robot --id auto`: a robot takes the lowest id that no live robot holds.

Nothing hands out ids (DESIGN rule 2), so replicas of one container image pick their own:
each lists the robots' liveliness tokens (`alive/*`, the query `WorldLink.ensure_id_free`
makes for one id) and takes the lowest id from 1 up that has none.

The race: two robots that list the tokens before either has declared its own pick the
same id.  It is resolved in three steps:

1. A peer only knows the tokens of the peers it is linked to, and gossip links a new
   robot to the others one by one after it connects (seen in the compose demo: a robot
   listed [2, 4, 5] while 1 to 7 were live), so a robot first lists until two lists
   agree.  Then a random delay, from a generator seeded by hostname and pid (so that
   replicas started together differ), spreads simultaneous starts over a window that is
   long against the tens of milliseconds between the final list and the declared token.
2. `ensure_id_free`, just before the token is declared, catches a token that appeared
   meanwhile (`IdInUse`).
3. If both still declare the id, Zenoh merges the two tokens into one, and the world gives
   the body to whichever registers first and refuses the other ("live in another
   process", `IdInUse`).  The loser closes its session, waits a longer random delay and
   picks again; the winner's token outlives the loser's.  Until a world answers, the two
   share the id (both hear its radio).
"""

from __future__ import annotations

import asyncio
import logging
import os
import random
import socket
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import zenoh

from robotics.errors import IdInUse, RegistrationError
from world.errors import PayloadError
from world.net import liveliness_get
from world.protocol import MAX_ROBOT_ID, Keys, robot_id_from_key

if TYPE_CHECKING:
    from robotics.runtime import RobotOptions

log = logging.getLogger("swarm.robot")
FIRST_ID = 1
"""Auto ids start at 1, as `swarm-launch` numbers its robots."""
SETTLE_S = 0.3
"""A pick lists the tokens this far apart until two lists (and the peer count) agree..."""
SETTLE_MAX_S = 3.0
"""... or this long has passed."""
START_WINDOW_S = 2.0
"""Then it waits up to this long at random; each collision doubles the window (up to 16x)."""
MAX_ATTEMPTS = 8
LIST_TIMEOUT_S = 1.0


@dataclass
class AutoId:
    """One process' choice of id, across attempts (state of the process, not of a module)."""

    rng: random.Random = field(default_factory=lambda: random.Random(seed_text()))
    attempt: int = 0
    max_attempts: int = MAX_ATTEMPTS
    window_s: float = START_WINDOW_S
    settle_s: float = SETTLE_S
    chosen: int | None = None
    """The id of the latest pick, for messages."""

    def delay(self) -> float:
        return self.rng.uniform(0.0, self.window_s * 2 ** min(self.attempt, 4))

    async def pick(self, session: zenoh.Session, keys: Keys, issued: set[int] | None = None) -> int:
        """Wait for a settled view and the random delay, then take the lowest id that has no
        liveliness token (and, with `issued`, has credentials)."""
        settled = await settled_live_ids(session, keys, self.settle_s)
        await asyncio.sleep(self.delay())
        live = settled | await live_ids(session, keys)
        robot_id = self.chosen = lowest_free(live, issued=issued)
        log.info("robot id auto: took %d (live ids: %s)", robot_id, sorted(live) or "none")
        return robot_id


def seed_text() -> str:
    """Differs between containers (hostname) and between processes on one host (pid)."""
    return f"{socket.gethostname()}/{os.getpid()}"


def lowest_free(live: set[int], first: int = FIRST_ID, issued: set[int] | None = None) -> int:
    for robot_id in range(first, MAX_ROBOT_ID + 1):
        if robot_id not in live and (issued is None or robot_id in issued):
            return robot_id
    if issued is not None:
        raise RegistrationError(f"every robot id with credentials is live: {sorted(issued)}")
    raise RegistrationError(f"every robot id from {first} to {MAX_ROBOT_ID} is live")


async def live_ids(session: zenoh.Session, keys: Keys) -> set[int]:
    """Ids with a liveliness token now; malformed token keys are not ids and are skipped."""
    replies = await liveliness_get(session, keys.alive("*"), LIST_TIMEOUT_S)
    ids: set[int] = set()
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            ids.add(robot_id_from_key(str(reply.ok.key_expr), "alive"))
        except PayloadError:
            continue
    return ids


async def settled_live_ids(session: zenoh.Session, keys: Keys, step_s: float) -> set[int]:
    """Every id seen live in two lists `step_s` apart that agree, with no new peer between."""
    deadline = time.monotonic() + SETTLE_MAX_S
    seen = await live_ids(session, keys)
    peers = len(list(session.info.peers_zid()))
    while True:
        await asyncio.sleep(step_s)
        now = await live_ids(session, keys)
        now_peers = len(list(session.info.peers_zid()))
        settled = now == seen and now_peers == peers
        seen, peers = seen | now, now_peers
        if settled or time.monotonic() >= deadline:
            return seen


def _id_in_use(exc: BaseException) -> IdInUse | None:
    """The IdInUse inside (possibly nested) task-group exception groups, if there is one."""
    if isinstance(exc, IdInUse):
        return exc
    if isinstance(exc, BaseExceptionGroup):
        for inner in exc.exceptions:
            found = _id_in_use(inner)
            if found is not None:
                return found
    return None


async def run_with_auto_id(
    opts: RobotOptions, run: Callable[[RobotOptions], Awaitable[None]]
) -> None:
    """Run the robot; after an id collision, start it over with a freshly picked id."""
    auto = opts.auto_id
    if auto is None:
        await run(opts)
        return
    while True:
        try:
            await run(opts)
            return
        except Exception as exc:
            collision = _id_in_use(exc)
            if collision is None or auto.attempt + 1 >= auto.max_attempts:
                raise
            auto.attempt += 1
            log.warning(
                "robot id auto: collision (%s); picking again, attempt %d of %d",
                collision,
                auto.attempt + 1,
                auto.max_attempts,
            )
