"""Fast checks of the harness' pieces: schedules, invariants, command-line validation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from chaos import cli, schedule
from chaos.errors import ScheduleError
from chaos.invariants import Invariants
from world import router


def truth(t: float, robots: list[tuple[int, str, float, float]], cubes: int = 2) -> dict[str, Any]:
    return {
        "t": t,
        "arena": {"width": 1.0, "height": 1.0, "walls": []},
        "cube_size": 0.05,
        "cubes": [[0.2 + 0.1 * i, 0.2, 0.0] for i in range(cubes)],
        "robots": [
            {"id": i, "status": s, "pose": [x, y, 0.0], "radius": 0.06} for i, s, x, y in robots
        ],
    }


def test_an_inert_body_may_be_pushed_but_never_moves_by_itself() -> None:
    inv = Invariants(dict)
    inv.feed(truth(1.0, [(1, "inert", 0.5, 0.5), (2, "alive", 0.9, 0.9)]), 0.0)
    inv.feed(truth(1.2, [(1, "inert", 0.52, 0.5), (2, "alive", 0.9, 0.9)]), 0.1)
    assert not inv.not_propelled.ok and "moved 20.0 mm" in inv.not_propelled.examples[0]
    pushed = Invariants(dict)
    pushed.feed(truth(1.0, [(1, "inert", 0.5, 0.5), (2, "alive", 0.38, 0.5)]), 0.0)
    pushed.feed(truth(1.2, [(1, "inert", 0.52, 0.5), (2, "alive", 0.40, 0.5)]), 0.1)
    assert pushed.not_propelled.ok and pushed.not_propelled.checked == 1


def test_dead_processes_cubes_and_the_arena_are_checked() -> None:
    inv = Invariants(lambda: {1: 10.0})
    inv.feed(truth(1.0, [(1, "alive", 0.5, 0.5)]), 10.5)  # within the grace: not checked
    inv.feed(truth(1.2, [(1, "alive", 0.5, 0.5)]), 12.0)
    assert not inv.dead_inert.ok and inv.dead_inert.checked == 1
    inv.feed(truth(1.4, [(1, "inert", 0.5, 0.5)], cubes=1), 12.1)
    assert not inv.cubes.ok
    bad = truth(1.6, [])
    bad["cubes"][0] = [1.2, 0.5, 0.0]
    inv.feed(bad, 12.2)
    assert not inv.inside.ok
    inv.feed({"t": 2.0}, 12.3)  # a malformed message is a violation, not a crash
    assert inv.cubes.violations == 2


def test_a_seeded_schedule_is_repeatable_and_files_are_validated(tmp_path: Path) -> None:
    counts = {schedule.KILL_ROBOT: 3, schedule.HANG_ROBOT: 1}
    a = schedule.random_schedule(np.random.default_rng(5), counts, (10.0, 20.0))
    b = schedule.random_schedule(np.random.default_rng(5), counts, (10.0, 20.0))
    assert a == b and len(a) == 4 and all(10 <= f.at <= 20 for f in a)
    good = tmp_path / "s.json"
    good.write_text(json.dumps({"faults": [{"kind": "hang_robot", "at": 3, "robot": 2}]}))
    (spec,) = schedule.load(good)
    assert spec.duration == schedule.DEFAULT_DURATION_S["hang_robot"] and spec.robot == 2
    for bad in (
        [{"kind": "meteor", "at": 1}],
        [{"kind": "kill_robot"}],
        [{"kind": "kill_robot", "at": "soon"}],
        [{"kind": "kill_robot", "at": 1, "robot": True}],
        [{"kind": "radio_loss", "at": 1, "loss": 2}],
        [{"kind": "kill_robot", "at": 1, "colour": "red"}],
        {"faults": "none"},
    ):
        good.write_text(json.dumps(bad))
        with pytest.raises(ScheduleError):
            schedule.load(good)
    good.write_bytes(b"\xff\xfe")
    with pytest.raises(ScheduleError):
        schedule.load(good)


@pytest.mark.parametrize(
    "argv",
    [
        ["--robots", "0"],
        ["--kill", "-1"],
        ["--window", "20:10"],
        ["--partitions", "1"],
        ["--schedule", "/nonexistent.json"],
        ["--schedule", "x.json", "--kill", "1"],
        ["--figures", "/nonexistent.json"],
        ["--scenario", "/nonexistent.json"],
    ],
)
def test_wrong_flags_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        code = cli.main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    assert "swarm-chaos" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--listen", "7447"], ["--connect", "tcp/host:x"], ["--bad"]])
def test_router_refuses_bad_endpoints(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        router.main(argv)
    assert exc.value.code == 2


def test_router_runs_and_stops_on_sigterm() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "world.router", "--listen", "tcp/127.0.0.1:0"],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    assert "listening on tcp/127.0.0.1:0" in proc.stderr.readline()
    proc.terminate()
    assert proc.wait(timeout=20) == 0
    assert "router stopped" in proc.stderr.read()
