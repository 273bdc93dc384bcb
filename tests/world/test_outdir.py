"""Admin `checkpoint` and `snapshot` write only inside the world's --out-dir (world/outdir.py)."""

from __future__ import annotations

import logging
import os
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest

from tests.helpers import ReplyError, RunningWorld
from world import checkpoint
from world.errors import PayloadError
from world.outdir import MAX_NAME, OutDir

WorldFactory = Callable[..., Awaitable[RunningWorld]]


@pytest.fixture
def out(tmp_path: Path) -> OutDir:
    (tmp_path / "out").mkdir()
    return OutDir(tmp_path / "out")


@pytest.mark.parametrize("name", ["../x", "../../x", "a/../../x", "/tmp/x", "", ".", "a/\0b"])
def test_names_that_leave_the_directory_are_refused(out: OutDir, name: str) -> None:
    with pytest.raises(PayloadError):
        out.write(name, b"data")
    assert not (out.root.parent / "x").exists()
    assert list(out.root.iterdir()) == []


def test_a_long_name_is_refused_without_being_echoed(out: OutDir) -> None:
    name = "a/" * 2048
    with pytest.raises(PayloadError) as err:
        out.write(name, b"data")
    assert len(str(err.value)) < 120 and str(MAX_NAME) in str(err.value)


def test_symlinks_are_never_followed(out: OutDir, tmp_path: Path) -> None:
    target = tmp_path / "target"
    target.write_bytes(b"keep")
    (out.root / "leaf.json").symlink_to(target)
    (out.root / "dir").symlink_to(tmp_path)
    (out.root / "dangling").symlink_to(tmp_path / "nowhere")
    for name in ("leaf.json", "dir/target", "dir/new.json", "dangling"):
        for overwrite in (False, True):
            with pytest.raises(PayloadError):
                out.write(name, b"evil", overwrite=overwrite)
    assert target.read_bytes() == b"keep"
    assert not (tmp_path / "new.json").exists() and not (tmp_path / "nowhere").exists()


def test_an_existing_file_is_replaced_only_when_asked(out: OutDir) -> None:
    path = out.write("sub/dir/a.json", b"one")
    assert path == out.root / "sub" / "dir" / "a.json" and path.read_bytes() == b"one"
    assert (path.stat().st_mode & 0o777) == 0o600
    with pytest.raises(PayloadError, match="overwrite"):
        out.write("sub/dir/a.json", b"two")
    assert path.read_bytes() == b"one"
    inode = path.stat().st_ino
    out.write("sub/dir/a.json", b"two", overwrite=True)
    assert path.read_bytes() == b"two" and path.stat().st_ino != inode, "replaced whole"
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.json"], "no temp file left"


async def test_admin_writes_are_confined_to_the_out_dir(
    world_factory: WorldFactory, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = tmp_path / "out"
    root.mkdir()
    (tmp_path / "victim").write_bytes(b"keep")
    (root / "link.png").symlink_to(tmp_path / "victim")
    world = await world_factory(out_dir=str(root))
    c = world.client()
    for op in ("checkpoint", "snapshot"):
        for bad in ("../escape", str(tmp_path / "abs"), "link.png", "x" * 4096):
            with caplog.at_level(logging.WARNING, "swarm.world"), pytest.raises(ReplyError) as err:
                await world.admin(c, op, path=bad, overwrite=True)
            assert err.value.error == "PayloadError", (op, bad[:40], err.value.message)
            assert len(err.value.message) < 200
    assert sorted(os.listdir(tmp_path)) == ["out", "victim"]
    assert os.listdir(root) == ["link.png"] and (tmp_path / "victim").read_bytes() == b"keep"
    assert len(caplog.records) <= 2, "refusals log rate-limited, single lines"
    assert all(len(r.getMessage()) < 400 for r in caplog.records)

    saved = await world.admin(c, "checkpoint", path="ck.json")
    assert Path(saved["path"]) == root / "ck.json"
    assert checkpoint.load(root / "ck.json").t == saved["t"]
    with pytest.raises(ReplyError, match="overwrite"):
        await world.admin(c, "checkpoint", path="ck.json")
    again = await world.admin(c, "checkpoint", path="ck.json", overwrite=True)
    assert again["t"] >= saved["t"]
    png = await world.admin(c, "snapshot", path="shots/one.png")
    assert Path(png["path"]).read_bytes().startswith(b"\x89PNG")
    with pytest.raises(ReplyError, match="overwrite"):
        await world.admin(c, "snapshot", path="shots/one.png", overwrite="yes")
