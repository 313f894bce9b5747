"""Timers on the node clock, run by whoever polls them: no rclpy timer on simulated time.

Under `use_sim_time` rclpy's EventsExecutor re-examines every timer of a clock
at each /clock message and queues a dispatch of each timer that is due, again
at every message while the first dispatch still waits in the queue (rclpy
events_executor/timers_manager.cpp: UpdateTimers on each clock jump; the
dispatch runs the callback whether or not the timer is still due). An agent
host that fell behind by a few tenths of a second so queued the callbacks of
its 15 agents' deadline timers over and over, fell further behind, and did
not catch up for the rest of the run (a host's own timer, every 0.05 s of
wall time, came 1, 2, 4, 10, then 20 s late; thousands of commands expired).

Here an agent's timers are `Alarm`s: a period or a one-shot moment in s of the
node clock, run by `Alarms.poll(now)` from one steady-clock timer of the
process (agent_host, or the agent's own when it runs alone). A steady timer is
queued at most once at a time, so a process that falls behind runs each due
alarm once when it catches up, and never more callbacks than alarms.
"""
from __future__ import annotations

import math
from typing import Callable


class Alarm:
    """A timer on the node clock: fires `callback` at `due` (s), then every `period` s while not cancelled
    (`periodic`), or once. Mirrors the part of rclpy's Timer the agent uses (reset, cancel, is_canceled)."""

    def __init__(self, alarms: "Alarms", period: float, callback: Callable[[], None], periodic: bool):
        self._alarms = alarms
        self.period = float(period)
        self.callback = callback
        self.periodic = periodic
        self.due = math.inf  # node clock, s; inf: cancelled

    def reset(self, period: float | None = None) -> None:
        """Fire `period` s (default: the alarm's period) from now on the node clock."""
        if period is not None:
            self.period = float(period)
        self.due = self._alarms.now() + self.period
        self._alarms.earliest = min(self._alarms.earliest, self.due)
        self._alarms.longest = max(self._alarms.longest, self.period)

    def cancel(self) -> None:
        self.due = math.inf

    def is_canceled(self) -> bool:
        return self.due == math.inf


class Alarms:
    """The alarms of one node. `now` reads the node clock (s)."""

    def __init__(self, now: Callable[[], float]):
        self.now = now
        self._alarms: list[Alarm] = []
        self.earliest = math.inf  # no alarm is due before this (s); a lower bound, refreshed by poll
        self.longest = 0.0  # the longest period of any alarm, s

    def create(self, period: float, callback: Callable[[], None], autostart: bool = True,
               periodic: bool = True) -> Alarm:
        alarm = Alarm(self, period, callback, periodic)
        self._alarms.append(alarm)
        self.longest = max(self.longest, alarm.period)
        if autostart:
            alarm.reset()
        return alarm

    def poll(self, now: float) -> None:
        """Run every alarm due at node time `now` (s), each once, in the order they fell due; a periodic alarm
        is next due a period after its due time, or a period after now when it fell more than a period
        behind (missed periods are skipped, as rcl's timers skip them). An alarm due more than its period
        ahead was armed on a clock that has since jumped back (a node clock on system time until the first
        /clock message): it is re-armed a period from now."""
        if now < self.earliest:
            if now + self.longest >= self.earliest:
                return
            self._rearm_after_jump(now)
        due = sorted((alarm for alarm in self._alarms if alarm.due <= now), key=lambda alarm: alarm.due)
        for alarm in due:
            if alarm.due > now:  # cancelled or re-armed by an alarm run before it
                continue
            if alarm.periodic:
                alarm.due += alarm.period
                if alarm.due <= now:
                    alarm.due = now + alarm.period
            else:
                alarm.due = math.inf
            alarm.callback()
        self.earliest = min((alarm.due for alarm in self._alarms), default=math.inf)

    def _rearm_after_jump(self, now: float) -> None:
        for alarm in self._alarms:
            if alarm.due != math.inf and alarm.due - now > alarm.period:
                alarm.due = now + alarm.period
        self.earliest = min((alarm.due for alarm in self._alarms), default=math.inf)
