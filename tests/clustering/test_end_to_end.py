"""One seeded end-to-end clustering run: a world and two robot processes, lockstep, implicit.

The small arena keeps its five cubes away from the walls (the thesis' hard case, chapter
8, is measured by benchmarks/clustering_experiment.py instead); the run must end with
all of them in one cluster.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.robotics.support import child_env

SCENARIO = Path(__file__).parent / "data" / "small_arena.json"
LIMIT_SIM_S = 1500


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_two_robots_cluster_a_small_arena(tmp_path: Path) -> None:
    report, snapshot = tmp_path / "report.json", tmp_path / "arena.png"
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
            "4",
            "--strategy",
            "implicit",
            "--clock",
            "lockstep",
            "--quiet",
            "--timeout-sim",
            str(LIMIT_SIM_S),
            "--report",
            str(report),
            "--snapshot",
            str(snapshot),
        ],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=840,
        check=False,
    )
    assert report.exists(), done.stderr[-2000:]
    result = json.loads(report.read_text())
    assert done.returncode == 0, result
    assert result["clustered"] and result["clusters"] == 1 and result["largest_cluster"] == 5
    assert result["time_to_single_cluster_s"] <= LIMIT_SIM_S
    assert result["robots_alive_end"] == 2
    assert snapshot.stat().st_size > 1000
