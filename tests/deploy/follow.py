"""Waiting on what a compose service prints, as it prints it (`logs --follow`), instead of
polling the logs on a wall-clock interval."""

from __future__ import annotations

import re
import subprocess
import threading
from collections.abc import Callable
from pathlib import Path
from types import TracebackType


class LogFollower:
    """`docker compose ... logs --follow SERVICE`, read on a thread; `wait_for` wakes on
    every new line."""

    def __init__(self, compose_argv: list[str], service: str, env: dict[str, str], cwd: Path):
        self.text = ""
        self._changed = threading.Condition()
        self._proc = subprocess.Popen(
            [*compose_argv, "logs", "--follow", "--no-color", service],
            env=env,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        threading.Thread(target=self._read, name=f"follow {service}", daemon=True).start()

    def _read(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            with self._changed:
                self.text += line
                self._changed.notify_all()

    def wait_for(
        self, pattern: str, timeout: float, also: Callable[[], bool] = lambda: True
    ) -> bool:
        """Whether `pattern` shows in the log (and `also()` holds) within `timeout` s."""
        with self._changed:
            return self._changed.wait_for(
                lambda: re.search(pattern, self.text) is not None and also(), timeout
            )

    def close(self) -> None:
        self._proc.terminate()
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()

    def __enter__(self) -> LogFollower:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
