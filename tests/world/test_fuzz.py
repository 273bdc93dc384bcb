"""Garbage on every key the world listens to; afterwards the world must still be alive and right.

One world serves the whole module: it runs on an event loop in a background thread, and the
(synchronous) Hypothesis test hands each example's async work to that loop.  The world must
turn every bad input into an error reply or a counted rejection, never into an unexpected
exception, and its clock, its robots and its admin interface must keep working.

No payload carries a credential any more (who may send on which key is the router's
access policy, tests/security; an in-process world has no router): the fuzzer may drive
both robots and call every admin operation, but it never learns the bystander's `claim`,
so it must never take the bystander's body, while the victim's claim is in its strategies.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import threading
from collections.abc import Coroutine, Iterator
from dataclasses import dataclass, field
from typing import Any, TypeVar

import pytest
import zenoh
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tests import helpers
from tests.helpers import WAIT_S, ReplyError, RobotClient, RunningWorld, Watch
from world import net, scenario
from world.errors import PayloadError
from world.model import NoiseModel
from world.protocol import ADMIN_OPS, MAX_ADMIN_BYTES, MAX_COMMAND_BYTES, SENSORS, loads
from world.sim import ALIVE

T = TypeVar("T")
BYSTANDER, VICTIM, NEWCOMER = 1, 2, 77
"""The bystander's claim never reaches the fuzzer; the victim's does, with garbage fields."""
LISTENERS = ("register", "drive", "sensor", "admin", "ack", "liveliness")


class Sentinel(str):
    """Stands for a value the strategies cannot know; replaced when the message is sent."""


VICTIM_CLAIM = Sentinel("<victim claim>")


# the background world -----------------------------------------------------------------------
class LoopThread:
    """An event loop running forever in a daemon thread."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.errors: list[dict[str, Any]] = []
        self.loop.set_exception_handler(lambda loop, ctx: self.errors.append(ctx))
        self.thread = threading.Thread(target=self.loop.run_forever, name="fuzz-world", daemon=True)
        self.thread.start()

    def run(self, coro: Coroutine[Any, Any, T], timeout: float = WAIT_S) -> T:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(WAIT_S)
        self.loop.close()


class ErrorLog(logging.Handler):
    """Records ERROR logs of the world: `log.exception` marks an input it did not expect."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@dataclass
class Env:
    bg: LoopThread
    world: RunningWorld
    fuzzer: zenoh.Session
    bystander: RobotClient
    victim: RobotClient
    errors: ErrorLog
    baseline: int
    sent: dict[str, int] = field(default_factory=dict)


@pytest.fixture(scope="module")
def env() -> Iterator[Env]:
    bg = LoopThread()
    errors = ErrorLog()
    logging.getLogger("swarm.world").addHandler(errors)

    async def setup() -> Env:
        scen = scenario.generate(cubes=5, seed=2, noise=NoiseModel.off())
        # A short straggler timeout: the fuzzer may legitimately register bodies it never acks.
        world = await helpers.start_world(helpers.free_port(), scen, straggler_timeout=0.2)
        fuzzer = world.client()
        bystander = RobotClient(world.client(), world.keys, BYSTANDER).start()
        victim = RobotClient(world.client(), world.keys, VICTIM).start()
        await bystander.register(pose=[0.3, 0.3, 0.0])
        await victim.register(pose=[1.7, 1.7, 0.0])
        return Env(bg, world, fuzzer, bystander, victim, errors, world.server.rejections.total)

    e = bg.run(setup())
    yield e

    async def teardown() -> None:
        e.bystander.close()
        e.victim.close()
        await e.world.stop()

    bg.run(teardown())
    bg.close()
    logging.getLogger("swarm.world").removeHandler(errors)


# strategies ---------------------------------------------------------------------------------
CHUNK_CHARS = st.sampled_from(list("abcXYZ0123456789 -+._~é１٣\u200b"))
ids = st.one_of(
    st.sampled_from([BYSTANDER, VICTIM, str(BYSTANDER), str(VICTIM)]),  # bodies that exist
    st.integers(-5, 12_000),
    st.sampled_from(
        ["abc", "1.5", "01", " 1", "1 ", "+1", "-0", "0x1", "1e3", "１", "٣", "true", "null"]
    ),
    st.sampled_from(["NaN", "inf", "9" * 30, "é", "2_0", "\u200b1", "1\u200b"]),
    st.text(CHUNK_CHARS, min_size=1, max_size=10),
)
leaves = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["NaN", "Infinity", "-inf", "1e400", "é", "\ud800", "\x00", "A" * 300]),
)
junk = st.recursive(
    leaves,
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4)
    ),
    max_leaves=12,
)
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**400), 10**400),
    st.sampled_from([0, -1, 1e3, 1e4, -1e309, 10**400]),
    junk,
)
claims = st.one_of(
    st.sampled_from([VICTIM_CLAIM, "", "0" * 32, "é" * 40, "\ud800" * 16, "x" * 15, "c" * 129]),
    junk,
)
fields = st.fixed_dictionaries(
    {},
    optional={
        "claim": claims,
        "cmd": st.one_of(
            st.sampled_from(["speed", "straight", "turn", "curve", "stop", "state", "set_pose"]),
            junk,
        ),
        "pose": st.one_of(st.lists(numbers, max_size=4), junk),
        "poses": st.lists(st.one_of(st.lists(numbers, min_size=3, max_size=3), junk), max_size=3),
        "indices": st.one_of(st.lists(st.one_of(st.integers(-3, 40), junk), max_size=3), junk),
        "speed": numbers,
        "v": numbers,
        "w": numbers,
        "distance": numbers,
        "angle": numbers,
        "seq": st.one_of(st.integers(-(2**70), 2**70), junk),
        "next_t": numbers,
        "seed": numbers,
        "t": numbers,
        "path": junk,
    },
).flatmap(
    lambda d: st.dictionaries(st.text(max_size=8), junk, max_size=3).map(lambda x: {**x, **d})
)


def big(limit: int) -> bytes:
    return b'{"claim":"' + b"x" * (limit + 1) + b'"}'


raw_payloads = st.one_of(
    st.binary(max_size=64),
    st.binary(max_size=32).map(lambda b: b"\xff\xfe" + b),  # never UTF-8
    st.sampled_from(
        [
            b"",
            b"{",
            b"[]",
            b'"str"',
            b"NaN",
            b'{"claim": NaN}',
            b'{"claim": "\xff\xfe"}',
            b'{"v": Infinity, "w": -Infinity}',
            b'{"next_t": 1e400}',
            b'{"seq": ' + b"9" * 4000 + b"}",
            b'{"seed": ' + b"1" * 5000 + b', "cubes": 1}',
            b'{"next_t": 1' + b"0" * 400 + b', "claim": "x", "seq": 1}',
            b'{"t": 1e400}',
            b"[" * 2000 + b"]" * 2000,
            b'{"a":' * 1300 + b"1" + b"}" * 1300,
            b"[" * 200_000,
            big(MAX_COMMAND_BYTES),
            big(MAX_ADMIN_BYTES),
        ]
    ),
)
payloads = st.one_of(
    st.tuples(st.just("json"), fields, st.booleans()),
    st.tuples(st.just("json"), junk, st.booleans()),
    st.tuples(st.just("raw"), raw_payloads, st.just(False)),
    st.tuples(st.just("none"), st.none(), st.just(False)),
)
sensor_names = st.one_of(st.sampled_from(SENSORS), st.text(CHUNK_CHARS, min_size=1, max_size=8))
admin_ops = st.one_of(st.sampled_from(ADMIN_OPS), st.text(CHUNK_CHARS, min_size=1, max_size=8))
targets = st.one_of(
    st.tuples(st.sampled_from(["register", "drive", "ack", "token"]), ids, st.none()),
    st.tuples(st.just("sensor"), ids, sensor_names),
    st.tuples(st.just("admin"), st.none(), admin_ops),
)
messages = st.tuples(targets, payloads)


# sending ------------------------------------------------------------------------------------
def resolve(obj: Any, env: Env) -> Any:
    if obj is VICTIM_CLAIM:
        return env.victim.claim
    if isinstance(obj, dict):
        return {k: resolve(v, env) for k, v in obj.items()}
    if isinstance(obj, list):
        return [resolve(v, env) for v in obj]
    return obj


def encode(spec: tuple[str, Any, bool], env: Env) -> bytes | None:
    kind, body, ascii_only = spec
    if kind == "none":
        return None
    if kind == "raw":
        return bytes(body)
    text = json.dumps(resolve(body, env), allow_nan=True, ensure_ascii=ascii_only)
    return text.encode("utf-8", "surrogatepass")  # lone surrogates make invalid UTF-8


def key_for(env: Env, kind: str, rid: Any, name: str | None) -> str:
    k = env.world.keys
    if kind == "admin":
        return k.admin(str(name))
    if kind == "sensor":
        return k.sensor(rid, str(name))
    return {"register": k.register, "drive": k.drive, "ack": k.ack, "token": k.alive}[kind](rid)


def is_safe_admin(op: str, payload: bytes | None) -> bool:
    """Keep operator work bounded, now that every admin request is acted on: no checkpoint
    or snapshot with a path (it would write that file), no reset with a cube count (it may
    try to place 2000, seconds of work).  Every other operation, pause and pause_at too,
    goes through; `still_correct` undoes them."""
    try:
        msg = loads(payload or b"{}", MAX_ADMIN_BYTES)
    except PayloadError:
        return True  # refused before any operation looks at it
    if op in ("checkpoint", "snapshot"):
        return "path" not in msg
    if op == "reset":
        return "cubes" not in msg
    return True


async def send_batch(
    session: zenoh.Session, env: Any, batch: list[Any], every_query_arrives: bool = True
) -> list[str]:
    """Send `batch` from `session`; the kinds of message that went out.  Every listener
    answers every query it receives, even garbage, exactly once; without
    `every_query_arrives` (a router's policy may drop a query) a query gets at most one."""
    tokens, sent = [], []
    for (kind, rid, name), spec in batch:
        payload = encode(spec, env)
        if kind == "admin" and not is_safe_admin(str(name), payload):
            continue
        try:
            key = key_for(env, kind, rid, name)
            if kind == "token":
                tokens.append(session.liveliness().declare_token(key))
            elif kind == "ack":
                session.put(key, payload or b"")
            else:
                replies = await net.query(session, key, payload, timeout=10.0)
                expected = (1,) if every_query_arrives else (0, 1)
                assert len(replies) in expected, (key, payload and payload[:100], replies)
        except zenoh.ZError:
            continue  # not a valid key expression on the client side: nothing was sent
        sent.append(kind)
    await asyncio.sleep(0)
    for token in tokens:
        token.undeclare()
    return sent


async def throw(env: Env, batch: list[Any]) -> None:
    for kind in await send_batch(env.fuzzer, env, batch):
        env.sent[kind] = env.sent.get(kind, 0) + 1


async def answers_status(env: Env) -> dict[str, Any]:
    assert not env.world.task.done(), "the world loop has ended"
    return await env.world.admin(env.fuzzer, "status")


# the test -----------------------------------------------------------------------------------
def _json(body: Any) -> tuple[str, Any, bool]:
    return ("json", body, True)


REGRESSIONS: list[list[Any]] = [
    # A look-alike key for a live robot: its token must not count as robot 2's.
    [(("token", " 2", None), _json({})), (("token", "02", None), _json({}))],
    # Non-ASCII claims, for a live id of another process and for the victim's own.
    [(("register", BYSTANDER, None), _json({"claim": "é" * 40}))],
    [(("register", VICTIM, None), _json({"claim": "\ud800" * 16, "pose": [1, 1, 0]}))],
    [(("register", BYSTANDER, None), ("json", {"claim": "\ud800" * 16}, False))],  # bad UTF-8
    [(("register", VICTIM, None), _json({"claim": VICTIM_CLAIM, "pose": [10**400, 1, 1]}))],
    [(("register", VICTIM, None), _json({"claim": VICTIM_CLAIM, "x": "é"}))],  # its own again
    [(("sensor", BYSTANDER, "psd"), ("json", {"x": "\ud800"}, False))],
    [(("ack", VICTIM, None), _json({"seq": "é"}))],
    [(("admin", None, "pause_at"), _json({"t": "é"}))],
    # Integers beyond the float range (float() raises OverflowError).
    [(("drive", VICTIM, None), _json({"cmd": "speed", "v": 10**400}))],
    [(("ack", VICTIM, None), _json({"seq": 1, "next_t": 10**400}))],
    [(("register", 5, None), _json({"pose": [10**400, 1, 1]}))],
    # More digits than int() converts (ValueError), possible within the admin limit.
    [(("admin", None, "status"), ("raw", b'{"a": ' + b"1" * 5000 + b"}", False))],
    # Bare NaN / Infinity tokens and their string spellings.
    [(("drive", BYSTANDER, None), ("raw", b'{"cmd": "speed", "v": NaN}', False))],
    [(("drive", VICTIM, None), _json({"cmd": "speed", "v": "NaN"}))],
    [(("admin", None, "speed"), _json({"speed": float("inf")}))],
    [(("admin", None, "pause_at"), _json({"t": float("inf")}))],
    # Operations that act, each undone by still_correct.
    [(("admin", None, "pause"), _json({})), (("admin", None, "pause_at"), _json({"t": 1e9}))],
    [(("admin", None, "reset"), _json({"seed": 7})), (("admin", None, "checkpoint"), _json({}))],
]


FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
"""Seeded (derandomized), no example database: every run throws the same garbage."""
batches = st.lists(messages, min_size=1, max_size=4)


def test_garbage_on_every_key_leaves_the_world_alive_and_correct(env: Env) -> None:
    @FUZZ
    @given(batch=batches)
    def one_batch(batch: list[Any]) -> None:
        env.bg.run(throw(env, batch))
        env.bg.run(answers_status(env))  # also lets the world handle the acks sent before
        assert not env.bg.errors, f"an exception escaped into the world's loop: {env.bg.errors}"
        unexpected = [r.getMessage() for r in env.errors.records]
        assert not unexpected, f"the world met input it did not expect: {unexpected}"

    for regression in REGRESSIONS:
        one_batch = example(batch=regression)(one_batch)

    one_batch()
    assert set(env.sent) == {"register", "drive", "sensor", "admin", "ack", "token"}
    env.bg.run(still_correct(env))
    assert not env.bg.errors, f"exceptions escaped into the world's loop: {env.bg.errors[:3]}"
    unexpected = [r.getMessage() for r in env.errors.records]
    assert not unexpected, f"the world met input it did not expect: {unexpected[:5]}"


async def still_correct(env: Env) -> None:
    world, c = env.world, env.fuzzer
    status = await answers_status(env)
    assert status["rejected_total"] > env.baseline
    # Undo what operator-level garbage may have changed: a pause_at still pending is met
    # at once by one in the past, then the clock resumes.
    await world.admin(c, "pause_at", t=0.0)
    await world.admin(c, "resume")
    await world.admin(c, "speed", speed=1.0)
    await world.admin(c, "remove_cubes", indices=list(range(status["cubes"])))

    metrics = Watch(c, world.keys.metrics)
    m = await metrics.wait_for(lambda m: m["rejected_total"] >= status["rejected_total"])
    for listener in LISTENERS:
        assert m["rejected"].get(listener, 0) > 0, (listener, m["rejected"])

    # Both robots still hold their bodies and obey.  No fuzzed registration took the
    # bystander's: its own claim still re-registers it, and a different one is refused.
    assert world.sim.record(BYSTANDER).status == ALIVE
    assert (await env.bystander.register(retry=False))["ok"]
    with pytest.raises(ReplyError, match="live in another process"):
        await RobotClient(c, world.keys, BYSTANDER).register(retry=False)
    assert (await env.bystander.drive("stop"))["v"] == 0.0
    assert world.sim.record(VICTIM).status == ALIVE
    assert (await env.victim.register(retry=False))["ok"]

    # A newcomer registers where the world finds room, its clock advances in lockstep and it
    # obeys.  It turns on the spot: whatever bodies the fuzzer left around cannot block that.
    await env.victim.drive("stop")
    async with RobotClient(world.client(), world.keys, NEWCOMER) as robot:
        await robot.register()
        t0 = world.sim.t
        await robot.wait_clock(lambda clock: clock["t"] > t0 + 1.0)
        start = world.sim.arena.robot_pose(NEWCOMER).theta
        await robot.drive("turn", angle=math.pi / 2, speed=2.0)
        done = await robot.wait_done()
        assert done["pose"][2] == pytest.approx(math.pi / 2, abs=math.radians(1.0))
        turned = world.sim.arena.robot_pose(NEWCOMER).theta - start
        assert math.degrees(math.remainder(turned, math.tau)) == pytest.approx(90.0, abs=1.0)
