"""How old the swarm poses are when a robot acts on them (real time), from their stamps alone.

The poses carry the time they were taken (sim time, or the motion-capture
clock), which need not share an epoch with this computer's clock. Their
arrival times on this computer's monotonic clock differ from the stamps by an
unknown offset plus each message's delay; the smallest difference seen over
the last `window` messages estimates the offset (the least delayed message).
The age of poses stamped s, at monotonic time t, is then t - (s + offset):
queueing in this process included, which is what grows when agents fall
behind.
"""
from __future__ import annotations

from collections import deque


class PoseAge:
    """Args:
        window: poses messages over which the clock offset is the minimum.
    """

    def __init__(self, window: int = 100):
        self._offsets: deque[float] = deque(maxlen=window)

    def arrived(self, stamp_s: float, arrival_s: float) -> None:
        """A poses message stamped `stamp_s` (s) arrived at monotonic time `arrival_s` (s)."""
        self._offsets.append(arrival_s - stamp_s)

    def age(self, stamp_s: float, now_s: float) -> float:
        """Age (s, >= 0) at monotonic time `now_s` of the poses stamped `stamp_s`; 0 before any arrival."""
        if not self._offsets:
            return 0.0
        return max(0.0, now_s - (stamp_s + min(self._offsets)))
