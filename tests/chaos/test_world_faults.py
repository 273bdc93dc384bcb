"""The world killed with -9 and resumed from its checkpoint; partitions and radio across
hosts in network namespaces (as root)."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest

from chaos import schedule
from chaos.harness import run
from chaos.netns import Topology
from chaos.observe import Observer
from chaos.schedule import FaultSpec
from chaos.swarm import ChaosLauncher, Swarm
from robotics.runtime import connect
from tests.chaos.conftest import show, small_config
from tests.chaos.test_robot_faults import CLUSTER_LIMIT_S, PATIENT_S, invariants_held
from world.security import robot_user

WAIT_S = 60.0

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]


@pytest.mark.timeout(900)
async def test_the_world_killed_and_resumed_keeps_every_cube_and_the_clustering_completes() -> None:
    rep = await run(
        small_config(
            [FaultSpec(schedule.KILL_WORLD, 9.0, duration=1.0)],
            checkpoint_every=2.0,
            until="clustered",
            straggler_timeout=PATIENT_S,
            timeout_sim=CLUSTER_LIMIT_S,
            timeout_wall=800.0,
        )
    )
    show(rep)
    (kill,) = rep["faults"]
    assert kill["ok"], kill
    assert kill["detected_after_s"] < 1.0, "robots see the world's token go at once"
    assert kill["detail"]["robots_reclaimed"] == 2
    assert 0 <= kill["detail"]["sim_s_lost"] <= 2.5, "back to the last checkpoint"
    assert rep["robots_alive_end"] == 2
    invariants_held(rep)
    assert rep["clustered"], (
        f"{rep['largest_cluster']}/5 in {rep['clusters']} clusters at {rep['sim_time_s']:.0f} s"
    )
    assert rep["time_to_single_cluster_s"] > 9.0, "the resumed world finished the clustering"


@pytest.mark.usefixtures("netns_root")
async def test_a_partitioned_robot_host_rejoins_after_healing() -> None:
    rep = await run(
        small_config([FaultSpec(schedule.PARTITION, 5.0, robot=2, duration=5.0)], netns=True)
    )
    show(rep)
    (cut,) = rep["faults"]
    assert cut["ok"], cut
    assert cut["detail"]["noticed_as"] == "straggler"
    assert "inert_after_s" in cut["detail"], "the 3 s lease expired: the body went inert"
    assert cut["detail"]["rejoined_as"] in ("robot_reclaimed", "robot_revived")
    assert rep["robots_alive_end"] == 2
    invariants_held(rep)


@pytest.mark.usefixtures("netns_root")
async def test_radio_between_hosts_works_while_the_world_is_dead(tmp_path: Path) -> None:
    """Two robot processes on two hosts talk through the router after a kill -9 of the
    world (tests/robotics/radio_peer.py: the real runtime and Radio device)."""
    topology = await asyncio.to_thread(Topology().create)
    launcher = ChaosLauncher(world_name=f"radio-{topology.tag}", echo=False)
    swarm = Swarm(
        launcher, ["--log-level", "WARNING"], ["--cubes", "0"], [], tmp_path / "ck.json", topology
    )
    session = None
    try:
        await swarm.start_router()
        await swarm.router_listening(WAIT_S)
        session = await connect(launcher.net_options("operator"), WAIT_S)
        observer = Observer(session, swarm.keys)
        observer.declare()
        await swarm.start_world()
        assert await observer.wait(observer.world_up, WAIT_S), "the world came up"
        killed = time.time()
        await swarm.kill("world")
        assert await observer.wait(lambda: observer.world_gone_since(killed), WAIT_S)
        common = ["--world", launcher.world_name]
        for host in (1, 2):
            await asyncio.to_thread(topology.add_host, host)
        await launcher.spawn(
            "recv",
            "tests.robotics.radio_peer",
            [
                "recv",
                "--id",
                "2",
                "--expect",
                "30",
                *common,
                *swarm.net_flags(robot_user(2)),
            ],
            topology.exec_prefix(2),
        )
        await launcher.spawn(
            "send",
            "tests.robotics.radio_peer",
            [
                "send",
                "--id",
                "1",
                "--unicast",
                "2:20",
                "--broadcast",
                "10",
                "--receivers",
                "2",
                *common,
                *swarm.net_flags(robot_user(1)),
            ],
            topology.exec_prefix(1),
        )
        line = await launcher.wait_line("recv", '"role": "recv"', 0, WAIT_S)
        got = json.loads(line)
        assert got["stats"]["received"] == 30, got["stats"]
        assert len(got["got"]) == 30
        assert not swarm.running("world"), "all of it with the world dead"
        assert await launcher.wait("send", WAIT_S) == 0
    finally:
        if session is not None:
            session.close()
        await launcher.shutdown()
        await asyncio.to_thread(topology.close)
