"""Who broadcasts (thesis 4.7, 5.3 Broadcaster): the lowest robot id still heard, as in a bully election.

Only the broadcaster sends heartbeats (its announcements).  A robot leads when it has
heard no announcement from a lower id for `timeout_s`; it waits that long after starting
before it first claims, so that it hears a broadcaster already in office.  Two claimants
each hear the other's first announcement and the higher id falls silent.  When the
broadcaster dies its heartbeats stop and the next lowest id takes over one timeout later.
The radio's range makes the rule local: robots out of each other's range elect one
broadcaster per neighbourhood.  Times are simulated seconds; this class does no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Election:
    own_id: int
    started_at: float
    timeout_s: float
    heard: dict[int, float] = field(default_factory=dict)
    """When each robot's last announcement came."""

    def announced(self, sender: int, now: float) -> None:
        self.heard[sender] = now

    def leader(self, now: float) -> int | None:
        """The broadcaster as this robot sees it now (None: nobody yet)."""
        self.heard = {s: t for s, t in self.heard.items() if now - t <= self.timeout_s}
        alive = list(self.heard)
        if now - self.started_at >= self.timeout_s:
            alive.append(self.own_id)
        return min(alive, default=None)

    def leading(self, now: float) -> bool:
        return self.leader(now) == self.own_id
