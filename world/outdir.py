"""The world's output directory: where admin `checkpoint` and `snapshot` may write.

An admin request names a file; the world must not let that name reach anywhere else on
its host.  So a name is relative, has no `..`, is short, and every component is opened
with O_NOFOLLOW relative to the directory above it: a symlink planted in the directory
is refused, never followed.  An existing file is replaced only when the request says
`"overwrite": true`, and then whole (temp file in the same directory, then rename).
Operator paths given on the command line (`--checkpoint`, `--resume`) do not come here.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path

from world.errors import PayloadError

MAX_NAME = 255
"""Longest accepted name, in characters: a longer one is refused without being echoed."""
SHOWN = 60
"""At most this much of a refused name goes into an error message (and so the log)."""
_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


def _shown(name: str) -> str:
    return repr(name if len(name) <= SHOWN else name[:SHOWN] + "...")


class OutDir:
    """Resolves admin-requested names inside one directory and writes files there safely."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()
        """The operator's choice, resolved once at start-up (it may itself be a symlink)."""

    def parts(self, name: str) -> list[str]:
        """The components of a valid relative name; PayloadError says why a name is not."""
        if not isinstance(name, str) or not name:
            raise PayloadError("an output path must be a non-empty string")
        if len(name) > MAX_NAME:
            raise PayloadError(f"output path of {len(name)} characters exceeds {MAX_NAME}")
        if "\0" in name:
            raise PayloadError("output path contains a NUL character")
        if name.startswith(("/", "\\")) or os.path.isabs(name):
            raise PayloadError(
                f"output path {_shown(name)} is absolute; give a name relative to the "
                "world's --out-dir"
            )
        parts = [p for p in name.split("/") if p not in ("", ".")]
        if ".." in parts:
            raise PayloadError(f"output path {_shown(name)} leaves the world's --out-dir")
        if not parts:
            raise PayloadError(f"output path {_shown(name)} names no file")
        return parts

    def resolve(self, name: str) -> Path:
        """Where `name` would be written (validated, not checked on disk)."""
        return self.root.joinpath(*self.parts(name))

    def write(self, name: str, data: bytes, *, overwrite: bool = False, mode: int = 0o600) -> Path:
        """Write `data` to `name` inside the directory, creating missing subdirectories.

        Refused (PayloadError): a symlink anywhere on the way, an existing file without
        `overwrite`, anything but a regular file in the way with it."""
        parts = self.parts(name)
        path = self.root.joinpath(*parts)
        try:
            dfd = os.open(self.root, os.O_RDONLY | os.O_DIRECTORY)
            try:
                for part in parts[:-1]:
                    with contextlib.suppress(FileExistsError):
                        os.mkdir(part, 0o755, dir_fd=dfd)
                    nxt = os.open(part, _DIR_FLAGS, dir_fd=dfd)
                    os.close(dfd)
                    dfd = nxt
                self._put(dfd, parts[-1], data, overwrite, mode)
            finally:
                os.close(dfd)
        except PayloadError:
            raise
        except OSError as exc:  # strerror only: the filename may be the whole request
            if exc.errno in (errno.ELOOP, errno.ENOTDIR):
                raise PayloadError(
                    f"output path {_shown(name)} goes through a symlink or a non-directory"
                ) from None
            raise PayloadError(f"cannot write {_shown(name)}: {exc.strerror}") from None
        return path

    def _put(self, dfd: int, leaf: str, data: bytes, overwrite: bool, mode: int) -> None:
        tmp = f".{leaf[:200]}.{secrets.token_hex(4)}.partial"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, mode, dir_fd=dfd)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            try:
                existing = os.stat(leaf, dir_fd=dfd, follow_symlinks=False)
            except FileNotFoundError:
                existing = None
            if existing is not None:
                if stat.S_ISLNK(existing.st_mode):
                    raise PayloadError(f"output file {_shown(leaf)} is a symlink; not replaced")
                if not stat.S_ISREG(existing.st_mode):
                    raise PayloadError(f"output file {_shown(leaf)} is not a regular file")
                if not overwrite:
                    raise PayloadError(
                        f'output file {_shown(leaf)} exists; ask with "overwrite": true'
                    )
                os.replace(tmp, leaf, src_dir_fd=dfd, dst_dir_fd=dfd)
            else:
                # A hard link never replaces what appeared meanwhile (EEXIST), unlike rename.
                try:
                    os.link(tmp, leaf, src_dir_fd=dfd, dst_dir_fd=dfd, follow_symlinks=False)
                except FileExistsError:
                    raise PayloadError(f"output file {_shown(leaf)} appeared meanwhile") from None
                os.unlink(tmp, dir_fd=dfd)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp, dir_fd=dfd)
            raise
