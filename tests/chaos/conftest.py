"""Chaos tests run the real harness (chaos.harness.run): real processes, real networks."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from chaos.harness import ChaosConfig
from chaos.netns import leftover_namespaces
from chaos.schedule import FaultSpec

SMALL_ARENA = Path(__file__).parents[1] / "clustering" / "data" / "small_arena.json"


def small_config(faults: list[FaultSpec], **kwargs: Any) -> ChaosConfig:
    """The 1.2 m, 5-cube arena with 2 robots, lockstep, a fixed seed, generous timeouts."""
    kwargs.setdefault("robots", 2)
    kwargs.setdefault("until", "faults")
    kwargs.setdefault("timeout_wall", 150.0)
    kwargs.setdefault("fault_timeout", 45.0)
    kwargs.setdefault("quiet", False)  # the children's logs show in a failure's report
    return ChaosConfig(faults=faults, scenario=str(SMALL_ARENA), seed=4, **kwargs)


def show(rep: dict[str, Any]) -> None:
    """Print the summary (visible with -s, and in the failure report)."""
    from chaos.report import summary

    print("\n" + summary(rep))


@pytest.fixture
def netns_root() -> Iterator[None]:
    """Namespaces need root: fail (never skip) without it; and none may be left behind."""
    if os.geteuid() != 0:
        pytest.fail("the multi-host chaos tests need root (ip netns, veth); run them as root")
    before = set(leftover_namespaces())
    yield
    left = set(leftover_namespaces()) - before
    for name in left:  # clean up even so, then fail
        os.system(f"ip netns del {name}")
    assert not left, f"network namespaces left behind: {sorted(left)}"
