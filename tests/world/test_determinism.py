"""Seeded runs repeat exactly (one Generator per component, as Gymnasium's env checker asks)."""

from __future__ import annotations

import numpy as np

from world.model import Pose
from world.scenario import generate
from world.sim import Simulation


def run(seed: int) -> tuple[list[list[float]], list[float], list[list[float]], bytes]:
    sim = Simulation(generate(2.0, 2.0, 30, seed))
    for rid in (1, 2, 3):
        sim.spawn(rid)
    sim.spawn(4, Pose(1.0, 1.0, 0.5))
    for i, rid in enumerate(sorted(sim.robots)):
        sim.record(rid).controller.set_speed(0.2, 0.3 * (i - 1.5))
    psd: list[list[float]] = []
    for step in range(500):
        sim.step()
        if step % 50 == 0:
            psd += [sim.psd(rid) for rid in sorted(sim.robots)]
    frame = sim.camera_frame(4).tobytes()
    return (
        [r["pose"] for r in sim.truth()["robots"]],
        [c for p in sim.truth()["cubes"] for c in p],
        psd,
        frame,
    )


def test_same_seed_same_run_with_noise_on() -> None:
    a, b = run(11), run(11)
    assert a[0] == b[0] and a[1] == b[1] and a[2] == b[2] and a[3] == b[3]


def test_another_seed_another_run() -> None:
    a, b = run(11), run(12)
    assert not np.allclose(np.array(a[1]), np.array(b[1]))
