"""`swarm-demo` end to end: a world and two robot processes, lockstep, strategy implicit.

The issue's CI run: seeded, on a small arena, and it must end in one cluster.  A seeded
lockstep demo repeats itself exactly (the world starts paused, robots join one by one,
each robot's world requests go one at a time), so the run below is the same on every
machine like this one; a second test checks that repeatability directly.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.robotics.support import child_env

SCENARIO = Path(__file__).parent / "data" / "small_arena.json"
SEED = 3
"""The robots' seed (the scenario file fixes cubes, start poses and the world's noise)."""
LIMIT_SIM_S = 900
"""The run clusters at 178 simulated seconds; the limit leaves room, it is not a target.
(Seeds 1 to 4 all cluster within 900 s: README, "Clustering".)"""
REPEAT_SIM_S = 120
"""Long enough for both robots to push cubes about, so any divergence would show."""
REPORT_FIELDS = {
    "clustered",
    "time_to_single_cluster_s",
    "time_to_90pct_s",
    "sim_time_s",
    "interrupted",
    "wall_time_s",
    "cubes",
    "largest_cluster",
    "clusters",
    "robots_started",
    "robots_alive_end",
    "strategy",
    "seed",
    "cubes_against_walls",
    "final_cubes",
}


def run_demo(
    tmp_path: Path,
    limit_sim_s: float,
    name: str,
    strategy: str = "implicit",
    seed: int = SEED,
    extra: tuple[str, ...] = (),
) -> tuple[dict[str, Any], int]:
    """One `swarm-demo` run on the small arena; `extra`: more demo flags."""
    report, snapshot = tmp_path / f"{name}.json", tmp_path / f"{name}.png"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "clustering.demo",
            "--scenario",
            str(SCENARIO),
            "--robots",
            "2",
            "--seed",
            str(seed),
            "--strategy",
            strategy,
            *extra,
            "--clock",
            "lockstep",
            "--quiet",
            "--timeout-sim",
            str(limit_sim_s),
            "--report",
            str(report),
            "--snapshot",
            str(snapshot),
        ],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert report.exists(), done.stderr[-2000:]
    assert snapshot.stat().st_size > 1000
    result: dict[str, Any] = json.loads(report.read_text())
    return result, done.returncode


@pytest.mark.slow
@pytest.mark.timeout(1000)
def test_two_robots_push_five_cubes_into_one_cluster(tmp_path: Path) -> None:
    result, returncode = run_demo(tmp_path, LIMIT_SIM_S, "run")
    assert result.keys() >= REPORT_FIELDS
    assert result["cubes"] == 5 and len(result["final_cubes"]) == 5
    assert result["robots_started"] == 2 and result["robots_alive_end"] == 2
    assert result["strategy"] == "implicit" and result["seed"] == SEED
    assert result["clustered"], result
    assert returncode == 0
    assert result["clusters"] == 1 and result["largest_cluster"] == 5
    # The demo stops the world on seeing one cluster; on a loaded machine a few ticks pass
    # before the stop takes, so the clock may end a little later.
    assert result["time_to_single_cluster_s"] <= result["sim_time_s"] < LIMIT_SIM_S
    assert result["time_to_90pct_s"] <= result["time_to_single_cluster_s"]


@pytest.mark.slow
@pytest.mark.timeout(1000)
def test_a_seeded_lockstep_run_repeats_itself(tmp_path: Path) -> None:
    first, code = run_demo(tmp_path, REPEAT_SIM_S, "first")
    second, _ = run_demo(tmp_path, REPEAT_SIM_S, "second")
    assert code == 1 and not first["clustered"]  # too short to finish: the limit's exit code
    assert first["sim_time_s"] >= REPEAT_SIM_S
    assert first["final_cubes"] == second["final_cubes"]
