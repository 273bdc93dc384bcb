"""The top-down PNG snapshot (world.snapshot): written whole, or not at all."""

from __future__ import annotations

from pathlib import Path

from world.scenario import generate
from world.sim import Simulation
from world.snapshot import write_png

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_a_rewritten_snapshot_is_replaced_whole_and_leaves_no_partial_file(
    tmp_path: Path,
) -> None:
    """A watcher rewrites latest.png every few seconds while others read it (the compose
    demo); the new file takes the old one's place in one rename."""
    sim = Simulation(generate(cubes=5, seed=1))
    sim.spawn(1)
    path = tmp_path / "out" / "latest.png"
    write_png(sim.truth(), path)
    first = path.read_bytes()
    for _ in range(20):
        sim.step()
    old = path.stat().st_ino
    write_png(sim.truth(), path)
    assert first.startswith(PNG_MAGIC) and path.read_bytes().startswith(PNG_MAGIC)
    assert path.stat().st_ino != old
    assert [p.name for p in path.parent.iterdir()] == ["latest.png"]
