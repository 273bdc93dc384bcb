"""Bounding what listeners accept: rejection counters, rate-limited logs and rate limits."""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, field

LOG_INTERVAL_S = 5.0


@dataclass
class Rejections:
    """Counts every dropped input by listener and logs at most once per interval per listener."""

    logger: logging.Logger
    counts: Counter[str] = field(default_factory=Counter)
    _last_log: dict[str, float] = field(default_factory=dict)
    _suppressed: Counter[str] = field(default_factory=Counter)

    def reject(self, listener: str, reason: str) -> None:
        self.counts[listener] += 1
        now = time.monotonic()
        if now - self._last_log.get(listener, -LOG_INTERVAL_S) >= LOG_INTERVAL_S:
            extra = self._suppressed.pop(listener, 0)
            more = f" ({extra} more since the last report)" if extra else ""
            self.logger.warning("dropped input on %s: %s%s", listener, reason[:200], more)
            self._last_log[listener] = now
        else:
            self._suppressed[listener] += 1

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
