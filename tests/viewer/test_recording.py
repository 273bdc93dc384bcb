"""Recording a run to MCAP, replaying it (viewer and swarm-replay) and exporting an MP4."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import aiohttp
import cv2

from clustering.main import program
from tests.robotics.conftest import RobotFactory
from tests.robotics.support import executable, run_cli
from viewer import parse
from viewer.export import export_mp4, frame_times
from viewer.recording import Recorder, Recording
from viewer.sources import ReplaySource
from viewer.web import serving
from world import scenario
from world.model import NoiseModel

WAIT_S = 60.0
RUN_S = 6.0


async def record_run(world_factory: Any, robot_factory: RobotFactory, path: Path) -> Any:
    """A short seeded lockstep run with one clustering robot, recorded by the world."""
    scen = scenario.generate(1.2, 1.2, 8, seed=5, noise=NoiseModel.off())
    world = await world_factory(scen, stop_after_sim=RUN_S)
    recorder = Recorder(path, world.keys.world)
    world.server.taps.append(recorder.tap)
    recorder.subscribe(world.session, world.keys)
    devices = await robot_factory(world, 1, pose=(0.3, 0.6, 0.0))
    robot = asyncio.create_task(program("implicit", True)(devices))
    try:
        async with asyncio.timeout(WAIT_S):
            await asyncio.shield(world.task)
    finally:
        robot.cancel()
        await asyncio.gather(robot, return_exceptions=True)
        recorder.close()
    return world


async def test_a_recorded_run_replays_to_the_final_state_and_exports_a_video(
    world_factory: Any, robot_factory: RobotFactory, tmp_path: Path, artifacts: Path
) -> None:
    path = tmp_path / "run.mcap"
    world = await record_run(world_factory, robot_factory, path)
    final = parse.truth_obj(world.sim.truth())
    rec = Recording.load(path)
    assert rec.t1 >= RUN_S and rec.rejected == 0
    assert rec.final_truth["cubes"] == final["cubes"]
    assert rec.final_truth["robots"][0]["pose"] == final["robots"][0]["pose"]
    assert rec.metrics and rec.events[0][1]["event"] == "world_started"
    assert rec.lcds[1][-1][1]["lines"][0].startswith("Robot 1")
    assert any(s["behavior"] for _t, s in rec.statuses[1])
    assert rec.meta["world"] == world.keys.world

    # the viewer's replay: seek to the end over the WebSocket, the cubes are the final ones
    source = ReplaySource(rec, path.name)
    async with (
        serving(source, "127.0.0.1", 0) as url,
        aiohttp.ClientSession() as http,
        http.ws_connect(url + "ws") as ws,
    ):
        hello = json.loads((await ws.receive(timeout=WAIT_S)).data)
        assert hello["mode"] == "replay" and hello["t1"] == rec.t1
        await ws.send_str(json.dumps({"op": "seek", "t": rec.t1}))
        async with asyncio.timeout(WAIT_S):
            while True:
                msg = json.loads((await ws.receive()).data)
                if msg["type"] == "state" and msg["replay"]["t"] == rec.t1:
                    break
        rounded = [[round(v, 4) for v in c] for c in final["cubes"]]
        assert msg["cubes"] == rounded
        assert msg["robots"][0]["lcd"] is not None

    # the video: one frame per 1/fps of video, at `speed` simulated seconds per video second
    out = artifacts / "replay.mp4"
    info = export_mp4(rec, out, fps=10.0, speed=2.0, px_per_m=200)
    expected = math.floor((rec.t1 - rec.t0) * 10.0 / 2.0 + 1e-9) + 1
    assert info["frames"] == expected == len(frame_times(rec.t0, rec.t1, 10.0, 2.0))
    video = cv2.VideoCapture(str(out))
    frames = 0
    while True:
        ok, image = video.read()
        if not ok:
            break
        frames += 1
        assert image.shape == (info["height"], info["width"], 3)
    video.release()
    assert frames == expected
    assert (info["width"], info["height"]) == (280, 280)  # 1.2 m x 200 px + 2 x 20 px margins

    # swarm-replay's summary agrees
    done = await run_cli(executable("swarm-replay"), str(path))
    assert done.rc == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["t1"] == rec.t1 and summary["final"]["cubes"] == len(final["cubes"])


async def test_a_damaged_recording_is_refused_plainly(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 10)
    done = await run_cli(executable("swarm-replay"), str(bad))
    assert done.rc == 2 and "cannot read recording" in done.stderr
    done = await run_cli(executable("swarm-view"), "--replay", str(tmp_path / "missing.mcap"))
    assert done.rc == 2 and "cannot read recording" in done.stderr
