"""How long a real-time exchange round waits for its neighbours: learnt from how late they are.

A round that waits too little leaves out neighbours whose vectors were merely
late (network delay, a neighbour still busy), so the filter and the goal swaps
run without them; one that waits too long delays this robot's own next
message, and its neighbours' rounds then miss it in turn. The lag of a
neighbour's message is the time from when this robot started the round to
when that round's message arrived (0 when it was already there); the
deadline is a high quantile of the recent lags plus a margin, kept between a
floor (dt / 4: enough on a clean link) and a ceiling (0.8 dt: the step must
still end before the command watchdog, command_max_age = 0.25 s, fires).
Times are on the node clock (simulated seconds under use_sim_time).
"""
from __future__ import annotations

from collections import deque

import numpy as np

QUANTILE = 75  # percent of recent lags the deadline covers
MARGIN_S = 0.01  # s added to that quantile


class AdaptiveDeadline:
    """Args:
        floor_s, ceiling_s: bounds of the deadline, s.
        window: lags remembered.
    """

    def __init__(self, floor_s: float, ceiling_s: float, window: int = 200):
        self.floor_s, self.ceiling_s = float(floor_s), float(ceiling_s)
        self._lags: deque[float] = deque(maxlen=window)
        self._value = self.floor_s

    def heard(self, lag_s: float) -> None:
        """A neighbour's message of a round arrived `lag_s` s after this robot started that round."""
        self._lags.append(max(0.0, float(lag_s)))
        if len(self._lags) >= 10:
            wanted = float(np.percentile(self._lags, QUANTILE)) + MARGIN_S
            self._value = min(self.ceiling_s, max(self.floor_s, wanted))

    @property
    def seconds(self) -> float:
        """The deadline now, s."""
        return self._value
