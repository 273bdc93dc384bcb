"""The viewer's parts without a browser: frames maths, bounded parsing, page requests,
the web server's guards, robot telemetry and the world's camera view."""

from __future__ import annotations

import json
import math
from typing import Any

import aiohttp
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotics.telemetry import REPEAT_S, Detection, Telemetry
from tests import helpers
from tests.helpers import RobotClient, Watch, ask, ask_json, assert_steady
from viewer import parse
from viewer.commands import Command, parse_command
from viewer.errors import BadRequest
from viewer.frames import own_to_arena
from viewer.live import AdminError, LiveFeed
from viewer.sources import LiveSource, LiveView, Source, View, reply
from viewer.state import SERIES_LIMIT, LiveState, Series, robot_views
from viewer.web import serving
from world.errors import PayloadError, WorldError
from world.protocol import Keys, dumps

TRUTH = {
    "t": 1.5,
    "arena": {"width": 2.0, "height": 2.0, "walls": []},
    "cube_size": 0.05,
    "cubes": [[1.0, 1.0, 0.0]],
    "robots": [
        {
            "id": 3,
            "pose": [1.0, 0.5, math.pi / 2],
            "status": "alive",
            "odometry": [0.2, 0.0, 0.0],
            "hue": 210.0,
            "radius": 0.06,
            "stalled": False,
        }
    ],
}
LCD_KEY = "swarm/w/robot/3/lcd"
STATUS_KEY = "swarm/w/robot/3/status"


# frames ------------------------------------------------------------------------------------------
def test_the_robot_itself_maps_onto_its_true_pose() -> None:
    true, odo = (1.2, 0.7, 2.0), (0.3, -0.4, -1.1)
    assert own_to_arena(true, odo, odo[:2]) == pytest.approx(true[:2])


def test_a_believed_point_keeps_its_offset_turned_by_the_frame_rotation() -> None:
    # The robot believes it is at (0.2, 0) heading 0 but really is at (1, 0.5) heading 90°:
    # the own-frame origin, 0.2 m behind it, is 0.2 m behind it in the arena too.
    x, y = own_to_arena(TRUTH["robots"][0]["pose"], [0.2, 0.0, 0.0], [0.0, 0.0])
    assert (x, y) == pytest.approx((1.0, 0.3))


# parsing -----------------------------------------------------------------------------------------
def test_valid_messages_parse_to_their_known_shape() -> None:
    assert parse.truth(dumps(TRUTH))["robots"][0]["id"] == 3
    lcd = parse.lcd(LCD_KEY, dumps({"id": 3, "t": 1.0, "lines": ["a", "b"]}))
    assert lcd == {"id": 3, "t": 1.0, "lines": ["a", "b"]}
    status = parse.status(
        STATUS_KEY,
        dumps(
            {
                "id": 3,
                "t": 1.0,
                "behavior": "Pusher",
                "cluster_point": [0.0, 0.0],
                "frame_t": 0.9,
                "detections": [[40, 10, 14]],
            }
        ),
    )
    assert status["behavior"] == "Pusher" and status["detections"] == [[40, 10, 14]]


@pytest.mark.parametrize(
    ("kind", "payload"),
    [
        ("lcd", b'{"id": 4, "t": 1, "lines": []}'),  # id differs from the key
        ("lcd", dumps({"id": 3, "t": 1, "lines": ["x" * 33]})),
        ("lcd", dumps({"id": 3, "t": 1, "lines": ["a"] * 8})),
        ("lcd", b'{"id": 3, "t": NaN, "lines": []}'),
        ("lcd", b"x" * 5000),
        (
            "status",
            dumps({"id": 3, "t": 1, "behavior": None, "cluster_point": [1.0], "detections": []}),
        ),
        ("status", dumps({"id": 3, "t": 1, "behavior": None, "detections": [[1, 5, 2]]})),
        ("status", dumps({"id": 3, "t": 1, "behavior": 7, "detections": []})),
        ("status", b"[1, 2]"),
    ],
)
def test_bad_robot_samples_are_refused(kind: str, payload: bytes) -> None:
    fn = parse.lcd if kind == "lcd" else parse.status
    with pytest.raises(PayloadError):
        fn(LCD_KEY if kind == "lcd" else STATUS_KEY, payload)


def test_bad_truth_is_refused_and_counted_and_the_last_good_one_kept() -> None:
    state = LiveState()
    state.on_truth(dumps(TRUTH))
    state.view()
    for bad in (
        {**TRUTH, "cubes": [[1.0, True, 0.0]]},
        {**TRUTH, "robots": [{**TRUTH["robots"][0], "pose": [1, 2]}]},
        {**TRUTH, "arena": "big"},
    ):
        state.on_truth(dumps(bad))
        assert state.view()["cubes"] == [[1.0, 1.0, 0.0]]
    state.on_truth(b"\xff" * 10)
    state.on_metrics(b"{}")
    state.on_event(b"[]")
    state.on_robot("lcd", "swarm/w/robot/07/lcd", b"{}")
    view = state.view()
    assert view["rejected"] == 7 and state.rejected["truth"] == 4


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_no_payload_crashes_a_parser(payload: bytes) -> None:
    state = LiveState()
    state.on_truth(payload)
    state.on_clock(payload)
    state.on_metrics(payload)
    state.on_event(payload)
    state.on_robot("lcd", LCD_KEY, payload)
    state.on_robot("status", STATUS_KEY, payload)
    state.view()


def test_the_cluster_point_is_drawn_in_the_arena_and_unknown_robots_appear() -> None:
    views = robot_views(
        parse.truth_obj(TRUTH),
        {5: ["Robot 5"]},
        {3: {"cluster_point": [0.0, 0.0], "behavior": "Explorer", "detections": []}},
        {3, 5},
    )
    three, five = views
    assert three["cluster"] == pytest.approx([1.0, 0.3]) and three["behavior"] == "Explorer"
    assert five["body"] is None and five["lcd"] == ["Robot 5"] and five["process"]


def test_the_chart_series_is_bounded_and_starts_over_with_a_new_world() -> None:
    series = Series()
    for i in range(SERIES_LIMIT + 10):
        series.add(i * 0.2, 0.5, 3)
    assert len(series.points) <= SERIES_LIMIT
    assert len(series.sample(100)) == 100 and series.sample(100)[-1][0] == pytest.approx(
        (SERIES_LIMIT + 9) * 0.2
    )
    series.add(0.1, 0.1, 9)  # time went back: a restarted world
    assert series.points == [(0.1, 0.1, 9)]


# page requests -----------------------------------------------------------------------------------
def test_page_requests_are_validated() -> None:
    assert parse_command('{"op":"key","id":2,"key":4}') == Command("key", robot_id=2, key=4)
    assert parse_command('{"op":"speed","speed":2.5}').value == 2.5
    assert parse_command('{"op":"pause"}') == Command("pause")
    for bad in (
        '{"op":"key","id":2,"key":5}',
        '{"op":"key","id":"2","key":1}',
        '{"op":"key","id":10000,"key":1}',
        '{"op":"speed","speed":0}',
        '{"op":"speed","speed":true}',
        '{"op":"reset"}',
        '{"op":"seek","t":-1}',
        "[]",
        "{" * 2000,
        '{"op":"pause","pad":"' + "x" * 2000 + '"}',
    ):
        with pytest.raises(BadRequest):
            parse_command(bad)


class _EchoView(View):
    def __init__(self) -> None:
        self.commands: list[Command] = []

    def poll(self) -> list[dict[str, Any]]:
        return []

    async def command(self, cmd: Command) -> dict[str, Any]:
        self.commands.append(cmd)
        return reply(cmd.op, True)


class _EchoSource(Source):
    def __init__(self) -> None:
        self.views: list[_EchoView] = []

    def hello(self) -> dict[str, Any]:
        return {"type": "hello", "mode": "test"}

    def open_view(self) -> View:
        self.views.append(_EchoView())
        return self.views[-1]


async def test_the_web_server_refuses_other_origins_and_answers_bad_requests() -> None:
    source = _EchoSource()
    async with serving(source, "127.0.0.1", 0) as url, aiohttp.ClientSession() as http:
        async with http.get(url) as page:
            assert page.status == 200 and "app.js" in await page.text()
        async with http.get(url + "static/app.js") as script:
            assert script.status == 200
        async with http.get(url + "static/../cli.py") as escape:
            assert escape.status in (403, 404)
        with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
            await http.ws_connect(url + "ws", headers={"Origin": "http://evil.example"})
        assert refused.value.status == 403
        origin = url.rstrip("/")
        async with http.ws_connect(url + "ws", headers={"Origin": origin}) as ws:
            assert json.loads((await ws.receive(timeout=10)).data)["mode"] == "test"
            await ws.send_bytes(b"\x00\x01")
            await ws.send_str("not json")
            answer = json.loads((await ws.receive(timeout=10)).data)
            assert not answer["ok"] and "bad request" in answer["message"]
            await ws.send_str('{"op":"key","id":1,"key":1}')
            assert json.loads((await ws.receive(timeout=10)).data)["ok"]
            for _ in range(40):  # beyond the rate limit: refused, never queued
                await ws.send_str('{"op":"pause"}')
            answers = [json.loads((await ws.receive(timeout=10)).data) for _ in range(40)]
            assert any(not a["ok"] and "a second" in a["message"] for a in answers)
    done = [c.op for c in source.views[0].commands]
    assert done[0] == "key" and 0 < done.count("pause") < 40


# telemetry ---------------------------------------------------------------------------------------
class _Session:
    def __init__(self) -> None:
        self.puts: list[tuple[str, dict[str, Any]]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, json.loads(payload)))


class _Timer:
    def now(self) -> float:
        return 12.5


async def test_telemetry_publishes_at_a_bounded_rate_and_sends_the_latest() -> None:
    session = _Session()
    telemetry = Telemetry(session, Keys("w"), 3, _Timer())  # type: ignore[arg-type]
    try:
        for i in range(50):
            telemetry.set_behavior(f"b{i}")
        telemetry.set_detections(12.4, [Detection(40, 10, 14)])
        assert len(session.puts) == 1  # the first at once, the rest wait for the interval
        await helpers.wait_until(lambda: len(session.puts) == 2, timeout=10)
        key, last = session.puts[-1]
        assert key == "swarm/w/robot/3/status"
        assert last["behavior"] == "b49" and last["detections"] == [[40, 10, 14]]
        assert last["frame_t"] == 12.4
        parse.status(key, dumps(last))  # what the robot sends, the viewer accepts
        # Nothing changed since: the only put still due is the slow repeat (read from the
        # loop timer it set, rather than by waiting wall time for it).
        assert telemetry._handle is not None and not telemetry._handle.cancelled()
        assert telemetry._handle.when() == pytest.approx(telemetry._last + REPEAT_S, abs=0.01)
        assert len(session.puts) == 2
    finally:
        telemetry.close()


# the world's camera view -------------------------------------------------------------------------
async def test_the_camera_view_returns_frames_the_robot_took(world: Any) -> None:
    client = world.client()
    view = world.keys.camera_view(4)

    async def shot() -> tuple[float, bytes]:
        sample = await ask(client, world.keys.sensor(4, "camera"), {})
        return json.loads(sample.attachment.to_bytes())["t"], sample.payload.to_bytes()

    async def seen(payload: dict[str, Any]) -> tuple[float, bytes]:
        sample = await ask(client, view, payload)
        meta = json.loads(sample.attachment.to_bytes())
        assert meta["id"] == 4 and meta["shape"] == [60, 80, 3]
        return meta["t"], sample.payload.to_bytes()

    async with RobotClient(client, world.keys, 4) as robot:
        await robot.register(pose=[1.0, 1.0, 0.0])
        with pytest.raises(helpers.ReplyError) as none_yet:
            await seen({})
        assert none_yet.value.error == WorldError.__name__
        first = await shot()
        await robot.drive("turn", angle=1.0, speed=2.0)
        await robot.wait_done()
        second = await shot()
        assert first[1] != second[1]  # the turn changed the view
        assert await seen({}) == second  # the latest frame
        assert await seen({"t": first[0]}) == first  # the frame taken at t, still kept
        assert await seen({"t": first[0] + 1000}) == second  # not kept: the latest
        status = await ask_json(client, world.keys.admin("status"), {})
        assert status["rejected_total"] == 0  # "no frame yet" is not bad input
        with pytest.raises(helpers.ReplyError):
            await seen({"pad": "x" * 300})


# world controls: who may is the router's policy; a read-only page offers none -------------------
async def test_a_live_page_controls_the_world_unless_read_only(world: Any) -> None:
    """`swarm-view` sends admin requests and key presses with no token in them (the router
    decides what gets through); `--read-only` makes the page offer no controls at all."""
    client = world.client()
    keys = Watch(client, world.keys.key(4))
    controls = LiveView(LiveFeed(client, world.keys, LiveState()))
    assert LiveSource(controls.feed).hello()["admin"] is True
    paused = await controls.command(Command("pause"))
    assert paused["ok"], paused
    await helpers.wait_until(lambda: world.server.status()["paused"])
    assert (await controls.command(Command("resume")))["ok"]
    await helpers.wait_until(lambda: not world.server.status()["paused"])
    assert (await controls.command(Command("key", robot_id=4, key=1)))["ok"]
    assert await keys.wait_for(lambda m: m.get("key") == 1) == {"key": 1}

    read_only = LiveView(LiveFeed(client, world.keys, LiveState(), admin=False))
    assert LiveSource(read_only.feed).hello()["admin"] is False
    for cmd in (Command("pause"), Command("speed", value=2.0), Command("key", robot_id=4, key=1)):
        refused = await read_only.command(cmd)
        assert not refused["ok"] and "read-only" in refused["message"], refused
    with pytest.raises(AdminError, match="read-only"):
        await read_only.feed.admin("resume")
    assert "t" in await read_only.feed.admin("status"), "status is for every page"
    await assert_steady(lambda: (world.server.status()["paused"], world.server.speed))
    assert not world.server.status()["paused"] and world.server.speed == 1.0
    assert len(keys.messages) == 1, "no key pressed by the read-only page"
