"""Bounding what listeners accept: rejection counters, rate-limited logs and rate limits."""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from dataclasses import dataclass, field

LOG_INTERVAL_S = 5.0


@dataclass
class LogLimiter:
    """At most one log line per key (a listener, a peer) per interval, the next one saying
    how many were held back: a peer repeating itself, once per message or per robot id,
    must not be able to fill the log."""

    logger: logging.Logger
    interval: float = LOG_INTERVAL_S
    max_keys: int = 4096
    """More keys than this: those not logged within the interval are forgotten."""
    _last: dict[str, float] = field(default_factory=dict)
    _held: Counter[str] = field(default_factory=Counter)

    def log(self, level: int, key: str, msg: str, *args: object, exc_info: bool = False) -> bool:
        """Log `msg % args` unless `key` was logged within the interval; True if logged."""
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self.interval:
            self._held[key] += 1
            return False
        held = self._held.pop(key, 0)
        if held:
            msg, args = f"{msg} (%d more since the last report)", (*args, held)
        self.logger.log(level, msg, *args, exc_info=exc_info)
        self._last[key] = now
        if len(self._last) > self.max_keys:
            for old in [k for k, t in self._last.items() if now - t >= self.interval]:
                del self._last[old]
                self._held.pop(old, None)
        return True

    def warning(self, key: str, msg: str, *args: object) -> bool:
        return self.log(logging.WARNING, key, msg, *args)


@dataclass
class Rejections:
    """Counts every dropped input by listener and logs at most once per interval per listener."""

    logger: logging.Logger
    counts: Counter[str] = field(default_factory=Counter)
    _log: LogLimiter = field(init=False)

    def __post_init__(self) -> None:
        self._log = LogLimiter(self.logger)

    def reject(self, listener: str, reason: str) -> None:
        self.counts[listener] += 1
        self._log.warning(listener, "dropped input on %s: %s", listener, reason[:200])

    @property
    def total(self) -> int:
        return sum(self.counts.values())


@dataclass
class TokenBucket:
    """At most `rate` events per second on average, with bursts of `burst`."""

    rate: float
    burst: float
    tokens: float = -1.0
    stamp: float = 0.0

    def allow(self, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        if self.tokens < 0:
            self.tokens, self.stamp = self.burst, now
        self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False
