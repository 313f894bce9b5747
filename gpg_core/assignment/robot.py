"""One robot's share of the assignment protocol: the rows [1, 1] of gpg_core.assignment.protocol, fed from messages.

A runtime (robot_agent) calls `round(now, positions, heard)` every
`round_time_s` of its clock, with the messages it received since its last round
(the newest of each sender), publishes what it returns, and reads `goal(...)` at
each control step. `following(positions)` says whose messages to receive. The
state and the step are those the batched form steps for every robot at once
(gpg_core.assignment.batched), so one robot computes exactly its row of that.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpg_core.assignment.links import GOAL_LINKS, links_of, possible_listeners
from gpg_core.assignment.plan import PlanCache, plan_quiet_rows, provisional_goals
from gpg_core.assignment.protocol import ENTRY_VALUES, Entries, Messages, ProtocolState, goal_list_id, protocol_round
from gpg_core.assignment.spares import held_goals

FOLLOW_MARGIN_M = 1.0  # m beyond the communication radius within which robots that may soon be links are followed


@dataclass(frozen=True, eq=False)
class AssignmentMessage:
    """One robot's message of a round (gpg_msgs_py.assignment carries it): sender id, the id of its goal list,
    its generation, its round, its table's digest and count of entries, its links, and entries [E, 7] (float64
    rows: robot id, stamp s, gone 0 / 1, x m, y m, generation, claim)."""

    sender: int
    epoch: int
    generation: int
    round: int
    digest: int
    known: int
    listed: tuple
    entries: np.ndarray

    def __eq__(self, other) -> bool:
        if not isinstance(other, AssignmentMessage):
            return NotImplemented
        return ((self.sender, self.epoch, self.generation, self.round, self.digest, self.known, self.listed)
                == (other.sender, other.epoch, other.generation, other.round, other.digest, other.known, other.listed)
                and np.array_equal(self.entries, other.entries))


def message_of(outbox: Messages, b: int = 0, q: int = 0) -> AssignmentMessage | None:
    """Row (b, q) of a round's messages as an AssignmentMessage (None where it sent nothing)."""
    if not outbox.sent[b, q]:
        return None
    filled = np.flatnonzero(outbox.slot_id[b, q] >= 0)
    slots = outbox.slots
    entries = np.empty((len(filled), ENTRY_VALUES))
    if len(filled):
        entries[:, 0], entries[:, 1] = outbox.slot_id[b, q, filled], slots.stamp[b, q, filled]
        entries[:, 2], entries[:, 3:5] = slots.gone[b, q, filled], slots.xy[b, q, filled]
        entries[:, 5], entries[:, 6] = slots.generation[b, q, filled], slots.claim[b, q, filled]
    listed = tuple(int(j) for j in outbox.listed[b, q] if j >= 0)
    return AssignmentMessage(int(outbox.sender[b, q]), int(outbox.epoch[b, q]), int(outbox.generation[b, q]),
                             int(outbox.round[b, q]), int(outbox.digest[b, q]), int(outbox.known[b, q]), listed, entries)


def inbox_of(messages: dict, num_ids: int, spec, reuse: tuple[Messages, np.ndarray] | None = None
             ) -> tuple[Messages, np.ndarray]:
    """(inbox [1, N], delivered [1, 1, N]) of a robot's received messages {sender id: AssignmentMessage, or a list
    of them, oldest first}: a sender's newest gives its header, and its row carries the entries of all of them
    of that goal list (a round merges every message that came since the round before). `reuse`: the pair this
    function returned for the robot's round before, filled anew in place where it is wide enough (the round
    reads a sender's row only where it is delivered, so only those rows are cleared)."""
    rows, heads, listed, carried = [], [], [], []
    links = spec.links + GOAL_LINKS
    width = spec.slots
    for sender, received in messages.items():
        n = int(sender)
        received = [received] if isinstance(received, AssignmentMessage) else list(received)
        if not received or not 0 <= n < num_ids:
            continue
        newest = received[0] if len(received) == 1 else max(received, key=lambda m: m.round)
        parts = [m.entries[:spec.slots] for m in received if len(m.entries) and m.epoch == newest.epoch]
        rows.append(n)
        heads.append((newest.epoch, newest.generation, newest.round, newest.digest, newest.known))
        named = list(newest.listed[:links])
        listed.append(named + [-1] * (links - len(named)))
        if parts:
            entries = parts[0] if len(parts) == 1 else np.concatenate(parts)
            carried.append((n, entries))
            width = max(width, len(entries))
    if reuse is not None and reuse[0].slot_id.shape[-1] >= width:
        inbox, delivered = reuse
        old = np.flatnonzero(delivered[0, 0])
        inbox.sent[0, old], inbox.listed[0, old], inbox.slot_id[0, old] = False, -1, -1
        delivered[0, 0, old] = False
    else:
        inbox = Messages.none(1, num_ids, spec)
        if width > spec.slots:
            inbox.slot_id = np.full((1, num_ids, width), -1, dtype=np.int64)
            inbox.slots = Entries.unknown((1, num_ids, width))
        delivered = np.zeros((1, 1, num_ids), dtype=bool)
    if rows:
        inbox.sent[0, rows], inbox.sender[0, rows] = True, rows
        (inbox.epoch[0, rows], inbox.generation[0, rows], inbox.round[0, rows], inbox.digest[0, rows],
         inbox.known[0, rows]) = np.array(heads, dtype=np.int64).T
        inbox.listed[0, rows] = listed
        delivered[0, 0, rows] = True
    for n, entries in carried:
        count = len(entries)
        inbox.slot_id[0, n, :count] = entries[:, 0]
        inbox.slots.stamp[0, n, :count] = entries[:, 1]
        inbox.slots.gone[0, n, :count] = entries[:, 2] > 0
        inbox.slots.xy[0, n, :count] = entries[:, 3:5]
        inbox.slots.generation[0, n, :count] = entries[:, 5]
        inbox.slots.claim[0, n, :count] = entries[:, 6]
    return inbox, delivered


class RobotAssignment:
    """Robot `robot_id`'s protocol state over a swarm of `num_robots` ids (ControllerConfig `config`)."""

    def __init__(self, config, robot_id: int, num_robots: int):
        self.config, self.spec = config, config.assignment
        self.robot_id, self.num_robots = int(robot_id), int(num_robots)
        self.state = ProtocolState.empty(np.array([[self.robot_id]]), self.num_robots)
        self.cache = PlanCache(limit=4)
        self.provisional_cache = PlanCache(limit=4)
        self.goals: np.ndarray | None = None
        self.last_goal = -1  # what `goal` gave last: its position links the robots standing there (links_of)
        self._links_key, self._links_cache = None, None
        self._following_key, self._following = None, []
        self._inbox: tuple[Messages, np.ndarray] | None = None  # inbox_of's arrays, filled anew each round
        self._outbox: Messages | None = None  # protocol_round's, likewise (message_of copies what it sends)

    @property
    def epoch(self) -> int:
        return int(self.state.epoch[0, 0])

    @property
    def planned(self) -> bool:
        return bool(self.state.planned[0, 0])

    @property
    def idle(self) -> bool:
        """Planned and quiet for quiet_rounds, nothing to send: its rounds between keep-alives change nothing but
        what was heard (gpg_core.assignment.schedule runs only the keep-alive ones, and those news wake)."""
        state = self.state
        return bool(state.planned[0, 0] and state.quiet[0, 0] > self.spec.quiet_rounds and not state.fresh[0, 0].any())

    def new_goals(self, goals: np.ndarray) -> None:
        """Join goal list `goals` [M, 2] (m): a new epoch, the table and plan start empty."""
        self.goals = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
        self.state.begin_epoch(np.array([goal_list_id(self.goals)]))

    def round(self, now: float, positions: np.ndarray, heard: dict, unhearable=()) -> AssignmentMessage | None:
        """One round at time `now` (s) on the swarm positions [N, 2] (m) this robot senses, with the messages
        heard since the last round {sender: AssignmentMessage or a list of them}; `unhearable`: robots whose
        messages cannot reach it yet (protocol_round's `hearable`). Returns this robot's message (None: silent)."""
        positions = np.asarray(positions, dtype=np.float64)
        inbox, delivered = self._inbox = inbox_of(heard, self.num_robots, self.spec, self._inbox)
        hearable = None
        if len(unhearable):
            hearable = np.ones((1, 1, self.num_robots), dtype=bool)
            hearable[0, 0, [j for j in unhearable if 0 <= j < self.num_robots]] = False
        outbox = protocol_round(self.spec, self.state, inbox, delivered, positions[None], now, self.config.comm_radius,
                                targets=self._target()[None, None], goals=None if self.goals is None else self.goals[None],
                                v_max=self.config.dynamics.v_max, links=self._links(positions), hearable=hearable,
                                outbox=self._outbox)
        self._outbox = outbox
        if self.goals is not None:
            plan_quiet_rows(self.spec, self.state, self.goals[None], self.cache)
        return message_of(outbox)

    def _links(self, positions: np.ndarray) -> np.ndarray:
        """[1, 1, k + GOAL_LINKS] its links at positions [N, 2] (m), made again only when they or its goal change
        (a control step's poses stay for several rounds)."""
        key = (positions.tobytes(), self.last_goal)
        if self._links_key != key:
            self._links_key = key
            self._links_cache = links_of(positions[None], self.state.ids, self.spec.links, self.config.comm_radius,
                                         self._target()[None, None])
        return self._links_cache

    def _target(self) -> np.ndarray:
        """[2] where the goal it holds is (m; nan: none)."""
        if self.goals is not None and 0 <= self.last_goal < len(self.goals):
            return self.goals[self.last_goal]
        return np.full(2, np.nan)

    def goal(self, positions: np.ndarray) -> int:
        """The goal this robot holds now (-1: none): its plan's, else its provisional goal from positions
        [N, 2] (m)."""
        if self.goals is None or len(self.goals) == 0:
            self.last_goal = -1
        elif not self.state.heading_provisional[0, 0]:
            self.last_goal = int(held_goals(self.state.plan_goal, len(self.goals))[0, 0])
        else:
            self.last_goal = int(provisional_goals(self.state, np.asarray(positions, dtype=np.float64)[None],
                                                   self.goals[None], self.config.observation.sense_radius,
                                                   np.ones((1, 1), dtype=bool), self.provisional_cache)[0, 0])
        return self.last_goal

    def following(self, positions: np.ndarray) -> list[int]:
        """The robots whose messages to receive: those that are or may soon be links either way (within the
        communication radius + FOLLOW_MARGIN_M of positions [N, 2], m), the robots at its goal among them."""
        positions = np.asarray(positions, dtype=np.float64)
        key = (positions.tobytes(), self.last_goal)
        if self._following_key != key:
            reach = self.config.comm_radius + FOLLOW_MARGIN_M
            links = links_of(positions[None], self.state.ids, self.spec.links, reach, self._target()[None, None])[0, 0]
            listeners = possible_listeners(self.robot_id, positions, self.spec.links, reach,
                                           max(reach, self.config.observation.sense_radius))
            self._following_key = key
            self._following = sorted(set(int(j) for j in links if j >= 0) | set(listeners))
        return list(self._following)


def warm_up(config) -> None:
    """Run a few rounds of a two-robot swarm and plan once: loads the compiled round (numba's cache) and the
    solvers, ~0.25-0.6 s the first time in a process, so that a robot pays it before its first poses rather than
    in its first control steps (it fell behind a step there and, every step as long as the control period, never
    caught up)."""
    robots = RobotAssignment(config, 0, 2)
    positions = np.array([[0.0, 0.0], [0.5, 0.0]])
    robots.new_goals(positions + 1.0)
    for number in range(robots.spec.quiet_rounds + 2):
        robots.round(number * robots.spec.round_time_s, positions, {})
    robots.goal(positions)
    robots.following(positions)
