"""Rule 1 of DESIGN.md: robots never read ground truth (poses, cube lists, metrics).

Checked twice: statically, over every robot-side module a `swarm-robot` process imports,
and at run time, by asking the world's observer publishers whether anyone subscribes
while robot processes of every strategy run.
"""

from __future__ import annotations

import asyncio
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from clustering.strategies import STRATEGIES
from tests.helpers import RunningWorld
from tests.robotics.support import child_env

ROOT = Path(__file__).resolve().parents[2]
OBSERVER_USE = re.compile(r"keys\.(truth|metrics|events)\b|observe/")


def robot_modules() -> list[Path]:
    code = (
        "import json, sys, clustering.main, clustering.strategies; "
        "print(json.dumps([getattr(m, '__file__', None) for m in list(sys.modules.values())]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    files = [Path(f) for f in json.loads(out.stdout) if f]
    return sorted(
        f
        for f in files
        if f.is_relative_to(ROOT / "robotics") or f.is_relative_to(ROOT / "clustering")
    )


def test_robot_code_never_names_an_observer_key() -> None:
    modules = robot_modules()
    assert any(m.name == "pusher.py" for m in modules) and any(
        m.name == "radio.py" for m in modules
    )
    offenders = [
        f"{m.relative_to(ROOT)}:{n}: {line.strip()}"
        for m in modules
        for n, line in enumerate(m.read_text().splitlines(), 1)
        if OBSERVER_USE.search(line)
    ]
    assert not offenders, "robot code touches observer keys:\n" + "\n".join(offenders)


@pytest.mark.slow
async def test_no_robot_process_subscribes_to_ground_truth(world: RunningWorld) -> None:
    server = world.server
    observers = [server._pub_truth, server._pub_metrics, server._pub_events]
    procs = [
        await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "clustering.main",
            "--id",
            str(10 + i),
            "--strategy",
            name,
            "--autostart",
            "--world",
            world.keys.world,
            "--connect",
            world.endpoint,
            "--log-level",
            "WARNING",
            env=child_env(),
            stdout=asyncio.subprocess.DEVNULL,
            stderr=asyncio.subprocess.DEVNULL,
        )
        for i, name in enumerate(sorted(STRATEGIES))
    ]
    try:
        async with asyncio.timeout(60):
            while sum(r.status == "alive" for r in server.sim.robots.values()) < len(procs):
                await asyncio.sleep(0.05)
            start = server.sim.t
            while server.sim.t < start + 5.0:  # five simulated seconds of every strategy at work
                assert not any(p.matching_status.matching for p in observers)
                await asyncio.sleep(0.05)
            # The check can see a subscriber: an observer's is noticed at once.
            spy = world.client().declare_subscriber(world.keys.truth, lambda _s: None)
            while not server._pub_truth.matching_status.matching:
                await asyncio.sleep(0.05)
            spy.undeclare()
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            await p.wait()
