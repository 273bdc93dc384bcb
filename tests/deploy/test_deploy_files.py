"""deploy/ stays in step with the project: pins, build context, and the scripts' flag checks.

Fast and without Docker; the real build and run are in test_compose.py.
"""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"


def _name(requirement: str) -> str:
    match = re.match(r"[A-Za-z0-9._-]+", requirement.strip())
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group(0)).lower()


def pins() -> dict[str, str]:
    lines = (DEPLOY / "requirements.txt").read_text().splitlines()
    reqs = [line.strip() for line in lines if line.strip() and not line.startswith("#")]
    return {_name(r): r for r in reqs}


def pyproject() -> dict[str, Any]:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_every_dependency_is_pinned_for_the_image() -> None:
    """The image installs with no index: a dependency missing here fails its build."""
    pinned = pins()
    missing = [d for d in pyproject()["project"]["dependencies"] if _name(d) not in pinned]
    assert not missing, f"add these (and their dependencies) to deploy/requirements.txt: {missing}"
    loose = [r for r in pinned.values() if "==" not in r]
    assert not loose, f"pin these exactly: {loose}"
    assert {"setuptools", "wheel"} <= set(pinned), "the build backend must be pinned too"


def test_every_package_is_in_the_build_context() -> None:
    """`.dockerignore` lists what is sent to the engine; a package left out is not installed."""
    ignore = (REPO / ".dockerignore").read_text().splitlines()
    includes = pyproject()["tool"]["setuptools"]["packages"]["find"]["include"]
    for pattern in includes:
        package = pattern.rstrip("*")
        assert f"!{package}/" in ignore, f".dockerignore must let {package}/ through"


@pytest.mark.parametrize(
    "argv",
    [
        ["build-base-image.sh", "--bogus"],
        ["build-base-image.sh", "--tag"],
        ["build-base-image.sh", "--tag", "bad tag!"],
        ["build-base-image.sh", "--mirror", "ftp://example"],
        ["fetch-wheels.sh", "--bogus"],
        ["fetch-wheels.sh", "--python"],
    ],
)
def test_scripts_refuse_bad_flags_with_status_2(argv: list[str]) -> None:
    proc = subprocess.run(
        ["bash", str(DEPLOY / argv[0]), *argv[1:]], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 2, proc
    assert proc.stderr.strip(), "a refusal says why"


def test_scripts_have_help() -> None:
    for script in ("build-base-image.sh", "fetch-wheels.sh"):
        proc = subprocess.run(
            ["bash", str(DEPLOY / script), "--help"], capture_output=True, text=True, check=False
        )
        assert proc.returncode == 0 and "usage:" in proc.stdout


def test_compose_file_uses_only_what_both_compose_versions_accept() -> None:
    text = (DEPLOY / "docker-compose.yml").read_text()
    # No top-level `version`: v2 warns that it is obsolete, and 1.29 (1.27 on) reads a file
    # without one as the Compose Specification (test_compose_v2.py runs `config` with both).
    assert not re.search(r"^version:", text, re.M), "drop `version`: compose v2 warns about it"
    for v2_only in ("pull_policy", "develop:", "include:", "dockerfile_inline", "!reset"):
        assert v2_only not in text, f"{v2_only} is not understood by docker-compose 1.29"
    assert "--id=auto" in text and "container_name" not in text, "robots must scale"
