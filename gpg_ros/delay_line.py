"""Messages seen late or not at all, inside an agent: the latency and loss a network would add.

The kernels here have no `netem`, so latency is injected where a message is
received: each one is held for D + U(-J, J) seconds of the node clock
(simulated time under `use_sim_time`), then handed to its callback; jitter can
reorder messages, as Wi-Fi does. `SeededDrop` loses each message with a fixed
probability from a seeded generator, so a unit test can lose exactly the same
messages every run.
"""
from __future__ import annotations

import heapq
import itertools
from typing import Any, Callable

import numpy as np


class DelayLine:
    """Holds (callback, payload) pairs until their release time.

    Args:
        delay: mean delay D, s (>= 0).
        jitter: half-width J of the uniform jitter, s (0 <= J <= D).
        seed: seed of the jitter's generator.
    """

    def __init__(self, delay: float, jitter: float = 0.0, seed: int = 0):
        if delay < 0 or jitter < 0 or jitter > delay:
            raise ValueError(f"receive delay {delay} s +- {jitter} s: expected 0 <= jitter <= delay")
        self.delay, self.jitter = float(delay), float(jitter)
        self._rng = np.random.default_rng(seed)
        self._heap: list[tuple[float, int, Callable[[Any], None], Any]] = []
        self._order = itertools.count()

    @property
    def active(self) -> bool:
        return self.delay > 0

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, now: float, callback: Callable[[Any], None], payload: Any) -> None:
        """Receive `payload` at node time `now` (s); `callback(payload)` runs once it is due."""
        late = self.delay + (self._rng.uniform(-self.jitter, self.jitter) if self.jitter > 0 else 0.0)
        heapq.heappush(self._heap, (now + late, next(self._order), callback, payload))

    def release(self, now: float) -> int:
        """Run the callbacks of every message due at node time `now` (s), oldest first; returns how many."""
        released = 0
        while self._heap and self._heap[0][0] <= now + 1e-12:
            _, _, callback, payload = heapq.heappop(self._heap)
            callback(payload)
            released += 1
        return released


class SeededDrop:
    """Loses each message with `probability`, reproducibly (seeded)."""

    def __init__(self, probability: float, seed: int = 0):
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"drop probability {probability}: expected 0 <= P <= 1")
        self.probability = float(probability)
        self._rng = np.random.default_rng(seed)
        self.dropped = 0

    def __call__(self) -> bool:
        """True: lose this message."""
        if self.probability <= 0.0:
            return False
        lost = bool(self._rng.random() < self.probability)
        self.dropped += lost
        return lost
