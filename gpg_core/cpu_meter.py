"""CPU time spent in one part of a program, measured where it runs.

A `CpuMeter` adds up the CPU time (s, of the calling thread: `time.thread_time`,
user + system) spent inside its `with` blocks; a block inside another of the
same meter is counted once. robot_agent meters its assignment with one, so
that benchmarks/cpu_by_thread.py can state the assignment's share of a
robot-step beside the process's total CPU, which /proc gives per thread only.
"""
from __future__ import annotations

import time


class CpuMeter:
    """`seconds`: CPU s spent so far inside `with meter:` blocks (nested blocks counted once)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0
        self._entered = 0.0

    def __enter__(self) -> "CpuMeter":
        if self._depth == 0:
            self._entered = time.thread_time()
        self._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.thread_time() - self._entered
