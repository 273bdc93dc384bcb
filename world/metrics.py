"""Clustering metrics for observers: which cubes form clusters.

Two cubes are linked when their centres are at most `link_distance` apart (default
1.5 cube edges: touching cubes at any rotation, plus a small gap a push leaves);
a cluster is a connected component of that graph.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_LINK_FACTOR = 1.5


@dataclass(frozen=True)
class ClusterStats:
    cubes: int
    clusters: int
    largest: int
    labels: tuple[int, ...]

    @property
    def single_cluster(self) -> bool:
        return self.cubes > 0 and self.clusters == 1

    @property
    def largest_fraction(self) -> float:
        return self.largest / self.cubes if self.cubes else 1.0


def clusters(xy: np.ndarray, link_distance: float) -> ClusterStats:
    """Connected components of cubes whose centres are within link_distance."""
    n = len(xy)
    if n == 0:
        return ClusterStats(0, 0, 0, ())
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    diff = xy[:, None, :] - xy[None, :, :]
    close = np.argwhere(np.einsum("ijk,ijk->ij", diff, diff) <= link_distance**2)
    for i, j in close:
        if i < j:
            parent[find(int(i))] = find(int(j))
    roots = [find(i) for i in range(n)]
    ids = {r: k for k, r in enumerate(dict.fromkeys(roots))}
    labels = tuple(ids[r] for r in roots)
    sizes = np.bincount(labels)
    return ClusterStats(n, len(ids), int(sizes.max()), labels)


def link_distance_for(cube_size: float, factor: float = DEFAULT_LINK_FACTOR) -> float:
    return cube_size * factor if math.isfinite(factor) and factor > 0 else cube_size
