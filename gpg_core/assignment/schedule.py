"""When one robot's assignment rounds run and what each hears: the runtime's side of the protocol, ROS-free.

robot_agent drives it with its clock (simulated time under use_sim_time) and the
messages it receives; nothing here knows about ROS.

- Real time: a round every `round_time_s` of the clock, hearing every message
  that came since the round before (a round merges them all: entries are news),
  on the newest positions. An idle robot (RobotAssignment.idle: planned, quiet,
  nothing to send) skips all but the keep-alive rounds, the first at or past
  each multiple of keepalive_every (`skips`; a timer that fires late or skips
  a tick still keeps the pace): the rounds between would change nothing
  but what was heard, so the protocol is the same as gpg-eval's, which runs them
  all; a message with news (`note_news`) wakes it for the next round.
- Lockstep: the R = dt / round_time_s rounds of control step k run after its
  command, round r = R k + i at time r round_time_s on the positions of step k,
  as gpg-eval runs them (gpg_core.assignment.batched). Round r hears the
  followed robots' messages of round r - 1; each robot sends one every round, a
  silent marker when the protocol has nothing to send, so a round waits for every
  robot it follows, or until `deadline_s` after it could first have run.
"""
from __future__ import annotations

import numpy as np

from gpg_core.assignment.kernel import sync_token
from gpg_core.assignment.protocol import round_of
from gpg_core.assignment.robot import AssignmentMessage, RobotAssignment


class AssignmentSchedule:
    """Robot `assignment`'s rounds (see module docstring).

    Args:
        assignment: the robot's protocol state.
        lockstep: rounds after each step (True) or on the clock (False).
        dt: the control step, s.
        deadline_s: the longest a lockstep round waits for the robots it follows, s.
    """

    def __init__(self, assignment: RobotAssignment, lockstep: bool, dt: float, deadline_s: float):
        self.assignment, self.lockstep, self.deadline_s = assignment, lockstep, deadline_s
        self.round_time = assignment.spec.round_time_s
        self.rounds_per_step = assignment.spec.rounds_per_step(dt)
        self.following: list[int] = []
        self.rounds_run = 0
        self.rounds_short = 0  # lockstep rounds that ran at their deadline without every followed robot's message
        self._inbox: dict[int, list[AssignmentMessage]] = {}  # real time: sender -> messages since the last round
        self._by_round: dict[int, dict[int, AssignmentMessage | None]] = {}  # lockstep: round -> sender -> message
        self._queue: list[int] = []  # lockstep: the rounds of this step still to run
        self._woken = False  # real time: news came since the last round
        self._positions: np.ndarray | None = None
        self._waiting_since: float | None = None

    def hear(self, sender: int, round_: int, message: AssignmentMessage | None) -> None:
        """A message of `sender`'s round `round_` (None: a silent marker, lockstep)."""
        if self.lockstep:
            if not self._queue or round_ >= self._queue[0] - 1:
                self._by_round.setdefault(int(round_), {})[int(sender)] = message
        elif message is not None:
            self._inbox.setdefault(int(sender), []).append(message)

    # ----- real time -----
    def note_news(self, message: AssignmentMessage | None) -> None:
        """Real time: a message with news for this robot (entries, another table or generation, another goal list)
        wakes it: its next round runs, keep-alive or not."""
        state = self.assignment.state
        if message is None or self._woken:
            return
        self._woken = (len(message.entries) > 0 or message.epoch != state.epoch[0, 0]
                       or sync_token(message.digest, message.generation) != sync_token(state.digest[0, 0],
                                                                                         state.generation[0, 0]))

    def skips(self, now: float) -> bool:
        """Real time: whether the round at `now` (s) is one an idle robot skips: not a keep-alive round (its
        number a multiple of keepalive_every) and nothing woke it."""
        if self._woken or not self.assignment.idle:
            return False
        every = self.assignment.spec.keepalive_every
        last = int(self.assignment.state.round[0, 0])  # the keep-alive round is the first run past a multiple
        return round_of(self.assignment.spec, now) // every <= last // every

    def follow(self, positions: np.ndarray) -> None:
        """Real time, before the first round: whom to follow, from positions [N, 2] (m), so that a runtime
        subscribes while the simulator still holds the clock at 0 and DDS matches the readers before the rounds
        begin (made at the first round instead, they missed the first 0.6 s of rounds: docs/assignment.md)."""
        self.following = self.assignment.following(np.asarray(positions, dtype=np.float64))

    def run(self, now: float, positions: np.ndarray, unhearable=()) -> AssignmentMessage | None:
        """Real time: the round at `now` (s) on positions [N, 2] (m), `unhearable` the robots whose messages
        cannot reach this one yet (a subscription not yet matched); returns the message to send (None: none)."""
        heard, self._inbox = self._inbox, {}
        self._woken = False
        message = self.assignment.round(now, positions, heard, unhearable)
        self.following = self.assignment.following(positions)
        self.rounds_run += 1
        return message

    # ----- lockstep -----
    def start_step(self, step: int, positions: np.ndarray, now: float) -> None:
        """Lockstep: queue the rounds of control step `step` on its positions [N, 2] (m); `now` (s) starts the
        first one's deadline."""
        first = self.rounds_per_step * int(step)
        self._queue = list(range(first, first + self.rounds_per_step))
        self._positions = np.asarray(positions, dtype=np.float64)
        self.following = self.assignment.following(self._positions)
        self._waiting_since = now
        self._by_round = {r: heard for r, heard in self._by_round.items() if r >= first - 1}

    @property
    def pending(self) -> bool:
        """Lockstep: rounds of the step remain."""
        return bool(self._queue)

    @property
    def next_round(self) -> int:
        return self._queue[0]

    def ready(self, now: float) -> bool:
        """Lockstep: the next round may run: every followed robot's message of the round before is here (none is
        awaited before the first round of all), or `deadline_s` has passed since it could first have run."""
        round_ = self._queue[0]
        heard = self._by_round.get(round_ - 1, {})
        if round_ == 0 or all(j in heard for j in self.following):
            return True
        return now - self._waiting_since >= self.deadline_s - 1e-9

    def run_next(self, now: float) -> tuple[int, AssignmentMessage | None]:
        """Lockstep: run the next round, at its own time r round_time_s; returns (round, message; None: silent)."""
        round_ = self._queue.pop(0)
        heard = self._by_round.get(round_ - 1, {})
        if round_ > 0 and not all(j in heard for j in self.following):
            self.rounds_short += 1
        messages = {j: [m] for j, m in heard.items() if m is not None}
        message = self.assignment.round(round_ * self.round_time, self._positions, messages)
        self._by_round.pop(round_ - 1, None)
        self._waiting_since = now
        self.rounds_run += 1
        return round_, message
