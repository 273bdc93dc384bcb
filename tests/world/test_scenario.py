"""Seeded cube placement: margins off the walls and out of the corners (world.scenario)."""

from __future__ import annotations

import pytest

from clustering.walls import ROOM_M
from world.errors import ScenarioError
from world.scenario import DEFAULT_CORNER_MARGIN_M, DEFAULT_WALL_MARGIN_M, generate


def wall_gaps(x: float, y: float, size: float = 2.0) -> tuple[float, float]:
    """(gap to the nearer side wall, gap to the nearer end wall) of a cube centre."""
    return min(x, size - x), min(y, size - y)


@pytest.mark.parametrize("seed", range(1, 41))
def test_cubes_keep_off_the_walls_and_out_of_the_corners(seed: int) -> None:
    for cube in generate(seed=seed).cubes:
        gx, gy = wall_gaps(cube.x, cube.y)
        assert min(gx, gy) >= DEFAULT_WALL_MARGIN_M
        assert max(gx, gy) >= DEFAULT_CORNER_MARGIN_M


def test_the_corner_margin_is_the_room_a_pusher_needs_behind_a_cube() -> None:
    assert DEFAULT_CORNER_MARGIN_M == ROOM_M


def test_seed_6_loses_its_corner_cube_and_other_layouts_stay() -> None:
    """The corner rule rejects draws, which changes only layouts that had a corner cube:
    seed 6's cube 0.17 and 0.19 m off two walls; seed 1 is as before."""
    old6 = generate(seed=6, corner_margin=0.0).cubes
    assert any(max(wall_gaps(c.x, c.y)) < DEFAULT_CORNER_MARGIN_M for c in old6)
    assert generate(seed=6).cubes != old6
    assert generate(seed=1).cubes == generate(seed=1, corner_margin=0.0).cubes


@pytest.mark.parametrize("margin", [-0.1, float("nan"), float("inf")])
def test_a_bad_corner_margin_is_refused(margin: float) -> None:
    with pytest.raises(ScenarioError, match="corner margin"):
        generate(corner_margin=margin)


def test_an_arena_all_corner_is_refused_with_a_clear_error() -> None:
    with pytest.raises(ScenarioError, match="corner margin"):
        generate(0.35, 0.35, 1, corner_margin=0.2)
    assert len(generate(0.35, 0.35, 1, corner_margin=0.0).cubes) == 1
