"""Robot faults on one host: kill -9 of half the swarm, robots added mid-run, a hang.

Each test runs the real harness: a router, a world and robot processes on the small
arena, lockstep clock, fixed seeds; faults fire at simulated times and every wait is on
an observed event with a timeout that fails the test.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from chaos import schedule
from chaos.harness import run
from chaos.schedule import FaultSpec
from tests.chaos.conftest import show, small_config

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]
JOIN_TARGET_S = 2.0
JOIN_LIMIT_S = 6.0
"""The target is 2 s; a loaded 2-core CI machine gets this margin (the figure is printed)."""
CLUSTER_LIMIT_S = 1500.0
"""Simulated seconds for the survivors to finish.  Seeded chaos runs repeat exactly (the
harness holds the lockstep clock at each fault), so this is a margin for code changes, not
for luck: the kill-half run clusters at 313 s and the world-kill run at 169 s (session 8)."""
PATIENT_S = 15.0
"""Straggler timeout of the clustering runs, as swarm-demo's: a robot merely slow on a
loaded machine is waited for, so the run depends less on load (a dead one goes with its
token, in milliseconds)."""


def invariants_held(rep: dict[str, Any]) -> None:
    for name in ("cubes_unchanged", "cubes_inside_arena"):
        check = rep["invariants"][name]
        assert check["ok"] and check["checked"] > 0, (name, check)
    for name in ("dead_bodies_inert", "inert_not_self_propelled"):
        assert rep["invariants"][name]["ok"], rep["invariants"][name]
    assert rep["cubes_start"] == rep["cubes_end"] == 5


@pytest.mark.timeout(900)
async def test_killing_half_the_robots_leaves_the_rest_to_finish_the_clustering() -> None:
    """Thesis 3: robots can be removed at any time, and the colony still clusters.  The
    killed robots' bodies are taken out of the arena (`remove_dead`): left standing in
    the 1.2 m arena as two more obstacles, they kept two survivors from finishing within
    1800 simulated seconds (README, "Chaos")."""
    faults = schedule.random_schedule(
        np.random.default_rng(7), {schedule.KILL_ROBOT: 2}, window=(5.0, 25.0)
    )
    rep = await run(
        small_config(
            faults,
            robots=4,
            remove_dead=True,
            until="clustered",
            straggler_timeout=PATIENT_S,
            timeout_sim=CLUSTER_LIMIT_S,
            timeout_wall=800.0,
        )
    )
    show(rep)
    kills = [f for f in rep["faults"] if f["kind"] == "kill_robot"]
    assert len(kills) == 2 and all(f["ok"] for f in kills), kills
    assert all(f["detected_after_s"] < 1.0 for f in kills), "body inert within a second"
    assert rep["robots_killed"] == 2 and rep["robots_alive_end"] == 2
    invariants_held(rep)
    assert rep["clustered"], (
        f"survivors left {rep['largest_cluster']}/5 in {rep['clusters']} clusters "
        f"at {rep['sim_time_s']:.0f} s"
    )
    assert rep["time_to_single_cluster_s"] > max(f["at"] for f in kills)


async def test_a_robot_added_mid_run_joins_and_takes_part() -> None:
    rep = await run(small_config([FaultSpec(schedule.ADD_ROBOT, 5.0)]))
    show(rep)
    (add,) = rep["faults"]
    assert add["ok"], add
    print(f"join time {add['detected_after_s']:.3f} s (target {JOIN_TARGET_S} s)")
    assert add["detected_after_s"] < JOIN_LIMIT_S, add
    assert rep["robots_started"] == 3 and rep["robots_alive_end"] == 3
    invariants_held(rep)


async def test_a_hung_robot_is_skipped_then_rejoins() -> None:
    # 2 s: 1 s past the straggler timeout and 1 s short of the 3 s Zenoh lease.
    rep = await run(small_config([FaultSpec(schedule.HANG_ROBOT, 5.0, robot=2, duration=2.0)]))
    show(rep)
    (hang,) = rep["faults"]
    assert hang["ok"], hang
    assert hang["detail"]["noticed_as"] == "straggler"
    assert 0.9 <= hang["detected_after_s"] < 2.5, "after the 1 s straggler timeout"
    assert hang["detail"]["sim_s_advanced_while_hung"] > 0, "the world kept advancing"
    assert hang["detail"]["rejoined_as"] in ("straggler_rejoined", "robot_reclaimed")
    assert rep["robots_alive_end"] == 2
    invariants_held(rep)


async def test_a_robot_hung_past_the_lease_loses_its_body_then_reclaims_it() -> None:
    """3.6 s, past the 3 s lease: the world sees the token go and the body go inert, and
    the robot must reclaim it when it runs again.  As a listening Zenoh peer, a robot failed
    to in 3 of 20 such runs (docs/protocol.md, "Network"); as a client, never in 20."""
    rep = await run(small_config([FaultSpec(schedule.HANG_ROBOT, 5.0, robot=2, duration=3.6)]))
    show(rep)
    (hang,) = rep["faults"]
    assert hang["ok"], hang
    assert hang["detail"]["rejoined_as"] in ("robot_reclaimed", "robot_revived"), hang
    assert rep["robots_alive_end"] == 2
    invariants_held(rep)
