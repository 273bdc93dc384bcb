"""`benchmarks/cluster_points.py`: agreement of cluster points, their jumps, cube clusters."""

from __future__ import annotations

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
