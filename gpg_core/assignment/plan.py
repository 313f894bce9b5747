"""A robot's goal: CAPT's assignment of the robots its table holds alive, and what it heads for until it has one.

Plan. The robots alive in a quiet table (gpg_core.assignment.protocol) whose
entries are of the robot's own generation, in the order of their ids, take
CAPT's assignment, argmin over one-to-one pairings of sum |x_j - g_phi(j)|^2
(gpg_core.capt.capt_assignment, rectangular when the counts differ), over the
goals that are theirs to share:

- not goal g of a robot g the table does not hold: every robot knows, without a
  word, that robot n starts holding goal n (any one-to-one start would do), so
  groups that cannot hear each other share out only the goals of their own
  robots and never take one goal twice (and goals past the robots' count, that
  no robot starts with);
- not claimed by a live robot of another generation (known, out of reach: it
  keeps what it holds), unless a robot of the plan stands on it.

The robot holds its own row's goal, or none (a spare). The positions are those
of the entries, where each robot stood when it joined the goal list or its
generation, so in a group that started connected the plan is CAPT's own; a
robot's plan changes only when its table does. Planning over every goal
instead, groups that start apart took the same goals and left others to no one
(the measurements are in docs/assignment.md).

Before its first plan of a goal list a robot heads for its goal in the CAPT of
itself and the robots it senses (at most GROUP nearest) over the goals nearest
to it: a plan of what it can see, remade each step (`provisional_goals`), that
sends neighbours to distinct goals near them while the flood runs.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np

from gpg_core.assignment.protocol import OCCUPIED_M, ProtocolSpec, ProtocolState, entry_hash
from gpg_core.capt import capt_assignment
from gpg_core.neighbors import nearest_within

GROUP = 12  # robots of a provisional plan: the robot and its nearest sensed

CACHED_PLANS = 64


class PlanCache:
    """Plans by key: rows with one plan input solve it once. A plan is (ids [K], goal of each [K])."""

    def __init__(self, limit: int = CACHED_PLANS):
        self.limit = limit
        self._plans: OrderedDict = OrderedDict()
        self.solved = 0  # plans solved (not taken from the cache)

    def plan(self, key: tuple, ids: np.ndarray, xy: np.ndarray, goals: np.ndarray, free: np.ndarray) -> tuple:
        """(ids, goal of each): CAPT of robots `ids` at xy [K, 2] over the goals [M, 2] where `free` [M]."""
        plan = self._plans.get(key)
        if plan is None:
            open_goals = np.flatnonzero(free)
            chosen = (capt_assignment(xy, goals[open_goals]) if len(ids) and len(open_goals)
                      else np.full(len(ids), -1, dtype=np.int64))
            plan = (ids, np.where(chosen >= 0, open_goals[np.maximum(chosen, 0)] if len(open_goals) else -1, -1))
            self._plans[key] = plan
            self.solved += 1
            if len(self._plans) > self.limit:
                self._plans.popitem(last=False)
        else:
            self._plans.move_to_end(key)
        return plan


def plan_input(state: ProtocolState, b: int, q: int, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(ids, xy [K, 2], free [M], key) of row (b, q)'s plan over goals [M, 2] (m): the live robots of its
    generation, where their entries put them, and the goals theirs to share (module docstring; a claim yields to a
    robot of the plan within OCCUPIED_M of the goal: it was made before that robot got there); the key names
    that input."""
    table = state.table[b, q]
    alive = table.alive
    current = alive & (table.generation == state.generation[b, q])
    ids = np.flatnonzero(current)
    claimed = table.claim[alive & ~current]
    claimed = claimed[(claimed >= 0) & (claimed < len(goals))]
    free = np.ones(len(goals), dtype=bool)
    if len(claimed) and len(ids):
        standing = np.linalg.norm(goals[claimed][:, None] - table.xy[ids][None], axis=-1).min(axis=1) <= OCCUPIED_M
        claimed = claimed[~standing]
    free[claimed] = False
    default_holder = np.arange(len(goals))
    held_by_default = default_holder < len(table.stamp)
    free[held_by_default] &= table.known[default_holder[held_by_default]]  # robot g's goal g stays its own
    # while this robot has not heard of it
    robots = entry_hash(ids, 0.0, False, table.xy[ids])
    reserved = entry_hash(-2, 0.0, False, np.zeros(2), 0, np.flatnonzero(~free))
    key = int(np.bitwise_xor.reduce(robots) if len(ids) else 0) ^ int(np.bitwise_xor.reduce(reserved) if (~free).any() else 0)
    return ids, table.xy[ids], free, key


def plan_quiet_rows(spec: ProtocolSpec, state: ProtocolState, goals: np.ndarray, cache: PlanCache,
                    active: np.ndarray | None = None) -> None:
    """Rows whose table stood quiet `quiet_rounds` rounds plan (goals [B, M, 2], m); in place."""
    due = ((state.quiet == spec.quiet_rounds) | ((state.quiet >= spec.quiet_rounds) & ~state.planned)) & (state.epoch >= 0)
    if active is not None:
        due &= active
    for b, q in zip(*np.nonzero(due)):
        ids, xy, free, key = plan_input(state, b, q, goals[b])
        if state.planned[b, q] and key == state.plan_key[b, q]:
            continue
        plan_ids, plan_goals = cache.plan((int(state.epoch[b, q]), key), ids, xy, goals[b], free)
        own = np.searchsorted(plan_ids, state.ids[b, q])
        state.plan_goal[b, q] = plan_goals[own] if own < len(plan_ids) and plan_ids[own] == state.ids[b, q] else -1
        state.plan_key[b, q] = key
        state.planned[b, q] = True


def provisional_goals(positions: np.ndarray, goals: np.ndarray, ids: np.ndarray, sense_radius: float,
                      rows: np.ndarray) -> np.ndarray:
    """[B, Q] the provisional goal of rows `rows` [B, Q] bool (-1 elsewhere) of robots `ids` [B, Q]: CAPT of the
    robot and its GROUP - 1 nearest robots within sense_radius (m) over the 2 GROUP goals nearest to it.
    positions [B, N, 2], goals [B, M, 2], m."""
    result = np.full(ids.shape, -1, dtype=np.int64)
    if not rows.any() or goals.shape[1] == 0:
        return result
    own = np.take_along_axis(positions, ids[..., None], 1)  # B x Q x 2
    group = nearest_within(own, positions, GROUP, sense_radius)  # the robot itself first (distance 0)
    near_goals = nearest_within(own, goals, 2 * GROUP)
    for b, q in zip(*np.nonzero(rows)):
        members = group.index[b, q][group.valid[b, q]]
        members = np.concatenate([[ids[b, q]], members[members != ids[b, q]]])
        candidates = near_goals.index[b, q][near_goals.valid[b, q]]
        chosen = capt_assignment(positions[b, members], goals[b, candidates])
        result[b, q] = candidates[chosen[0]] if chosen[0] >= 0 else -1
    return result
