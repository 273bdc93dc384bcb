"""`benchmarks/cluster_points.py`: agreement of cluster points, their jumps, cube clusters."""

from __future__ import annotations

from types import SimpleNamespace

from tests.helpers import benchmark_script

script = benchmark_script("cluster_points")


def test_points_agree_within_the_radius_of_one_of_them() -> None:
    places = [(0.0, 0.0), (0.2, 0.0), (0.4, 0.0), (1.5, 1.5)]
    assert script.agreeing(places, 0.25) == 3  # both neighbours of (0.2, 0)
    assert script.agreeing(places, 0.15) == 1
    assert script.agreeing([], 0.3) == 0


def test_a_jump_is_a_move_farther_than_the_radius_and_drift_is_none() -> None:
    drift = [(0.01 * i, 0.0) for i in range(50)]
    flips = [(0.0, 0.0), (0.5, 0.0), (0.52, 0.0), (0.0, 0.0)]
    assert script.jumps({1: drift, 2: flips}, 0.3) == {1: 0, 2: 2}


def test_cube_clusters_are_listed_largest_first_and_small_groups_left_out() -> None:
    row = [(1.0 + 0.06 * i, 1.0, 0.0) for i in range(4)]
    pair = [(0.3, 0.3, 0.0), (0.36, 0.3, 0.0)]
    triple = [(1.6, 0.4, 0.0), (1.66, 0.4, 0.0), (1.6, 0.46, 0.0)]
    found = script.cube_clusters({"cubes": row + pair + triple, "cube_size": 0.05})
    assert [size for size, _ in found] == [4, 3]
    (_, (x, y)), _ = found
    assert abs(x - 1.09) < 1e-9 and abs(y - 1.0) < 1e-9


def test_common_point_first_lasting_and_share_of_agreement() -> None:
    apart = [(0.0, 0.0), (1.0, 1.0)]
    together = [(0.5, 0.5), (0.6, 0.5)]
    samples = [(0.0, apart), (1.0, together), (2.0, apart), (3.0, together), (4.0, together)]
    found = script.common(samples, 0.3)
    assert (found.first, found.settled) == (1.0, 3.0)
    assert found.share == 0.75  # 3 of the 4 truths from t = 1 on


def test_no_common_point_without_two_robots_and_none_lasting_if_lost_at_the_end() -> None:
    alone = [(0.0, [(0.5, 0.5)]), (1.0, [])]
    assert script.common(alone, 0.3) == script.Common(None, None, 0.0)
    lost = [(0.0, [(0.5, 0.5), (0.6, 0.5)]), (1.0, [(0.5, 0.5), (1.6, 0.5)])]
    assert script.common(lost, 0.3) == script.Common(0.0, None, 0.5)
    stopped = [*lost[:1], (2.0, [])]  # robots stopped reporting: no disagreement
    assert script.common(stopped, 0.3) == script.Common(0.0, 0.0, 1.0)


def test_a_quorum_lets_one_stray_robot_disagree() -> None:
    stray = [(0.0, [(0.5, 0.5), (0.6, 0.5), (0.5, 0.6), (1.8, 1.8)])]
    assert script.common(stray, 0.3).first is None
    assert script.common(stray, 0.3, quorum=3) == script.Common(0.0, 0.0, 1.0)
    assert script.common(stray[:1], 0.3, quorum=9).first is None  # 9 > 4: all must agree


def test_the_largest_cluster_reaches_each_size_at_its_first_truth() -> None:
    def truth(together: int) -> dict[str, object]:
        row = [(1.0 + 0.06 * i, 1.0, 0.0) for i in range(together)]
        apart = [(0.2 + 0.3 * i, 0.3, 0.0) for i in range(4 - together)]
        return {"cubes": row + apart, "cube_size": 0.05}

    run = SimpleNamespace(  # the part of viewer.recording.Recording that `reached` reads
        truths=[(0.0, truth(1)), (5.0, truth(2)), (9.0, truth(3)), (12.0, truth(2))]
    )
    assert script.reached(run, [2, 3, 4]) == [5.0, 9.0, None]
