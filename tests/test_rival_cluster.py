"""`benchmarks/rival_cluster.py --synthetic`: the compact rival it builds is one cluster."""

from __future__ import annotations

import itertools
import math

import numpy as np

from tests.helpers import benchmark_script
from world.metrics import clusters, link_distance_for

script = benchmark_script("rival_cluster")


def test_a_synthetic_cluster_is_packed_cubes_that_do_not_overlap() -> None:
    cubes = script.hexagonal((1.0, 1.0), 19)
    gaps = [math.dist(a, b) for a, b in itertools.combinations(cubes, 2)]
    assert len(cubes) == 19
    assert min(gaps) >= script.SYNTHETIC_PITCH_M - 1e-9
    assert sum(g < script.SYNTHETIC_PITCH_M + 1e-9 for g in gaps) == 42  # a hexagon's edges


def test_the_synthetic_case_is_a_rival_beside_a_larger_cluster_of_the_given_mass() -> None:
    scenario = script.synthetic(7, 0.1)
    xy = np.array([(c.x, c.y) for c in scenario.cubes])
    labels = clusters(xy, link_distance_for(scenario.cube_size)).labels
    assert sorted(np.bincount(labels)) == [7, 19]
    assert scenario.cube_mass == 0.1
    scenario.validate()
