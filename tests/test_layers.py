"""The layers of DESIGN.md hold in the imports: world <- robotics <- clustering, and the
observers and tools (viewer, chaos) above them.  A lower layer never imports a higher one."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "world": {"robotics", "clustering", "chaos", "viewer"},
    "robotics": {"clustering", "chaos", "viewer"},
    "clustering": {"chaos", "viewer"},
    "viewer": {"chaos"},
}
KNOWN = {("world/cli.py", "viewer")}
"""The world's command line builds its MCAP recorder (issue 22: pass it in instead)."""


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_a_layer_imports_nothing_above_it(layer: str) -> None:
    bad = []
    for path in sorted((REPO / layer).rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        for package in sorted(imported_packages(path) & FORBIDDEN[layer]):
            if (rel, package) not in KNOWN:
                bad.append(f"{rel} imports {package}")
    assert not bad, bad
