"""Attacks on a secured swarm from foreign Zenoh sessions: with no or wrong credentials,
and with another robot's (docs/protocol.md, "Security").

Each attempt is refused or has no effect, and the swarm goes on.  "No effect" is seen
by the operator, who may read every key: a put the router drops never reaches it,
while the same put from the identity that may make it does (the control in each test).
"""

from __future__ import annotations

import asyncio
import json
import signal

import pytest
import zenoh

from tests.security.conftest import SecureSwarm
from world import net
from world.protocol import dumps

pytestmark = [pytest.mark.slow, pytest.mark.asyncio(loop_scope="module")]


def _client(swarm: SecureSwarm, *, link: str = "", ca: bool = True) -> zenoh.Config:
    """A stock client of the router without any user name, over the router's link or
    another protocol on its port."""
    assert swarm.launcher.deployment is not None
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    endpoint = f"{link}/127.0.0.1:{swarm.launcher.port}" if link else swarm.launcher.endpoint
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if ca:
        ca_file = str(swarm.launcher.deployment.root / "ca.pem")
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(ca_file))
    return conf


@pytest.mark.parametrize(
    "how", ["no user", "wrong password", "plain tcp", "tls over tcp", "unknown ca"]
)
async def test_a_process_without_its_credentials_cannot_join(swarm: SecureSwarm, how: str) -> None:
    with pytest.raises(zenoh.ZError):
        if how == "wrong password":
            swarm.session_as("robot-1", password="guessed")
        else:
            link = {"plain tcp": "tcp", "tls over tcp": "tls"}.get(how, "")
            conf = _client(swarm, link=link, ca=how != "unknown ca")
            zenoh.open(conf).close()
    await swarm.goes_on()


async def _queries_answered(session: zenoh.Session, key: str, payload: dict) -> int:
    replies = await net.query(session, key, dumps(payload), timeout=1.0)
    return len(replies)


async def test_another_robots_credentials_neither_drive_nor_read_robot_1(
    swarm: SecureSwarm,
) -> None:
    k = swarm.keys
    mallory = swarm.session_as("robot-2")
    ticks: list[str] = []
    mallory.declare_subscriber(k.tick(1), lambda s: ticks.append(str(s.key_expr)))
    mallory.declare_subscriber(k.ack(1), lambda s: ticks.append(str(s.key_expr)))
    for key, payload in [
        (k.drive(1), {"cmd": "speed", "v": 0.3, "w": 0.0}),
        (k.drive(1), {"cmd": "set_pose", "pose": [0.1, 0.1, 0.0]}),
        (k.sensor(1, "psd"), {}),
        (k.sensor(1, "camera"), {}),
        (k.register(1), {"claim": "x" * 32}),
    ]:
        assert await _queries_answered(mallory, key, payload) == 0, key
    # The control: the same session is answered on its own keys.
    assert await _queries_answered(mallory, k.sensor(2, "psd"), {}) == 1
    heard_ticks = len(swarm.heard.on_key("/robot/1/tick"))
    await swarm.goes_on()
    assert len(swarm.heard.on_key("/robot/1/tick")) > heard_ticks, "robot 1 is ticked"
    assert ticks == [], "robot 2's credentials receive nothing of robot 1's"


def _forged_clock(swarm: SecureSwarm, t: float) -> bytes:
    real = json.loads(swarm.heard.on_key("/clock")[-1])
    return dumps({**real, "t": t, "seq": real["seq"] + 1})


@pytest.mark.parametrize("user", ["robot-2", "operator", "observer"])
async def test_only_the_world_sets_the_clock(swarm: SecureSwarm, user: str) -> None:
    forger = swarm.session_as(user)  # its own session: not the listening one
    forged_t = swarm.clock_t() + 1000.0
    for _ in range(20):
        forger.put(swarm.keys.clock, _forged_clock(swarm, forged_t))
        forger.put(swarm.keys.tick(1), _forged_clock(swarm, forged_t))
    await swarm.goes_on()
    for suffix in ("/clock", "/robot/1/tick"):
        times = [json.loads(p)["t"] for p in swarm.heard.on_key(suffix)]
        assert max(times) < forged_t - 900, f"a forged {suffix} got through"


@pytest.mark.parametrize("user", ["robot-2", "observer"])
async def test_keys_control_and_admin_come_only_from_the_operator(
    swarm: SecureSwarm, user: str
) -> None:
    k = swarm.keys
    mallory = swarm.session_as(user)
    mallory.put(k.key(1), dumps({"key": 4}))
    mallory.put(k.key_all, dumps({"key": 4}))
    mallory.put(k.ctl(1), dumps({"op": "shutdown"}))
    for op in ("status", "pause", "speed"):
        assert await _queries_answered(mallory, k.admin(op), {"speed": 0.1}) == 0, op
    await swarm.goes_on()
    for suffix in ("/robot/1/key", "/robots/key", "/robot/1/ctl"):
        assert swarm.heard.on_key(suffix) == [], f"{user} put {suffix}"
    assert "robot 1" in swarm.launcher.alive()
    # The control: the operator's key press is let through.
    before = len(swarm.heard.on_key("/robot/2/key"))
    swarm.session_as("operator").put(k.key(2), dumps({"key": 1}))
    await swarm.advance(0.5)
    assert swarm.heard.on_key("/robot/2/key")[before:] == [dumps({"key": 1})]


async def test_radio_cannot_be_sent_in_another_robots_name(swarm: SecureSwarm) -> None:
    k = swarm.keys
    mallory = swarm.session_as("robot-2")
    fake = dumps({"v": 1, "from": 1, "kind": "announce", "body": {}})
    for to, sender in [("all", 1), (1, 0), (2, 1), ("all", 3)]:
        mallory.put(k.radio(to, sender), fake)
    mallory.put(k.radio(1, 2), fake)  # robot 2 speaking for itself is let through
    await swarm.goes_on()
    forged = [
        key for key, payload in swarm.heard.samples if payload == fake and "/from/2" not in key
    ]
    assert forged == [], forged
    assert fake in swarm.heard.on_key("/radio/to/1/from/2")


async def test_only_the_world_answers_a_robots_queries(swarm: SecureSwarm) -> None:
    k = swarm.keys
    asked: list[str] = []
    for user in ("robot-2", "observer", "operator"):
        fake = swarm.session_as(user)
        for key in (k.sensor(1, "*"), k.drive(1), k.register(1), k.admin("*")):
            fake.declare_queryable(
                key, lambda q: (asked.append(str(q.key_expr)), q.reply(q.key_expr, b"fake"))
            )
    await swarm.advance(0.5)
    robot_1 = swarm.session_as("robot-1")  # a second session of robot 1's own identity
    for _ in range(5):
        replies = await net.query(robot_1, k.sensor(1, "psd"), b"{}", timeout=2.0)
        assert len(replies) == 1 and replies[0].ok is not None
        assert "t" in json.loads(replies[0].ok.payload.to_bytes()), "the world's reply"
    status = await net.query(swarm.operator, k.admin("status"), b"{}", timeout=2.0)
    assert [r.ok.payload.to_bytes() != b"fake" for r in status if r.ok] == [True]
    assert asked == [], "a query reached a queryable that is not the world's"
    await swarm.goes_on()


async def test_a_dead_robots_body_stays_its_own(swarm: SecureSwarm) -> None:
    k = swarm.keys
    swarm.launcher.signal("robot 1", signal.SIGKILL)
    await swarm.launcher.wait("robot 1")
    async with asyncio.timeout(20):
        while next(r for r in (await swarm.status())["robots"] if r["id"] == 1)["token"]:
            await asyncio.sleep(0.1)
    mallory = swarm.session_as("robot-2")
    token = mallory.liveliness().declare_token(k.alive(1))
    assert await _queries_answered(mallory, k.register(1), {"claim": "m" * 32}) == 0
    await swarm.advance(0.5)
    robot = next(r for r in (await swarm.status())["robots"] if r["id"] == 1)
    assert robot["status"] != "alive" and not robot["token"], robot
    token.undeclare()
    events = len(swarm.heard.on_key("/observe/events"))
    await swarm.launcher.start_robot(1, ["--strategy", "wander", "--autostart"])
    await swarm.goes_on()
    since = [json.loads(p) for p in swarm.heard.on_key("/observe/events")[events:]]
    assert {"event": "robot_reclaimed", "robot": 1} in [
        {"event": e["event"], "robot": e.get("id")} for e in since
    ], since


@pytest.mark.parametrize(
    "path", ["../escape.png", "/tmp/escape.png", "a/../../escape.png", "link/x.png", "x" * 4000]
)
async def test_admin_paths_stay_in_the_worlds_output_directory(
    swarm: SecureSwarm, path: str
) -> None:
    """Even the operator writes only inside the world's --out-dir, never through a link."""
    outside = swarm.out_dir.parent / "outside"
    outside.mkdir(exist_ok=True)
    link = swarm.out_dir / "link"
    if not link.exists():
        link.symlink_to(outside, target_is_directory=True)
    operator = swarm.session_as("operator")
    for op in ("snapshot", "checkpoint"):
        replies = await net.query(operator, swarm.keys.admin(op), dumps({"path": path}), 5.0)
        assert len(replies) == 1 and replies[0].err is not None, (op, path)
        assert len(replies[0].err.payload.to_bytes()) < 400, "the error does not echo the path"
    assert not list(outside.iterdir()) and not (swarm.out_dir.parent / "escape.png").exists()
    # The control: a plain name is written inside it.
    ok = await net.query(operator, swarm.keys.admin("snapshot"), dumps({"path": "in.png"}), 5.0)
    assert ok and ok[0].ok is not None and (swarm.out_dir / "in.png").is_file()
    (swarm.out_dir / "in.png").unlink()
    await swarm.goes_on()


async def test_a_robot_is_told_who_listens_to_what_it_may_say(swarm: SecureSwarm) -> None:
    """Publishers' matching status works under the policy (subscriber-gated publishing,
    a radio sender waiting for its receivers): robot 2's radio inbox and the world's
    ack subscription are wider than any key robot 1 may use, yet robot 1 sees them."""
    robot_1 = swarm.session_as("robot-1")
    publishers = [robot_1.declare_publisher(k) for k in (swarm.keys.radio(2, 1), swarm.keys.ack(1))]
    async with asyncio.timeout(20):
        while not all(net.has_subscribers(p) for p in publishers):
            await asyncio.sleep(0.05)
    for p in publishers:
        p.undeclare()
    await swarm.goes_on()
