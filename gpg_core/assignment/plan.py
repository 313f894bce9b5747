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

Before its first plan of a goal list, and from when it takes up a new
generation until its first plan in it when its plan of the generation before
left out robots its table now holds alive (a group it met), a robot heads for a
provisional goal, remade each step (`provisional_goals`, anytime: it drives
while the flood runs): CAPT of itself and the robots it knows of (at most GROUP
nearest) over the 2 GROUP goals nearest to it, without the default holders'
reservation. The robots it knows of are those of its table, where their entries
put them, and those it senses that the table does not hold yet. So at the
start, when it has heard of no one, it is a plan of what it sees, and once a
connected group's flood is done (and the group is at most GROUP robots) it is
the plan itself, before the table has stood quiet: in real time, where rounds
are slow, the robots were otherwise driving to the goals of their
neighbourhood's plan for a second or more before turning (docs/assignment.md).
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np

from gpg_core.assignment.protocol import OCCUPIED_M, ProtocolSpec, ProtocolState, entry_hash
from gpg_core.capt import capt_assignment

GROUP = 48  # robots of a provisional plan at most: the robot and those it knows of nearest to it

CACHED_PLANS = 64
PLAN_DECIMALS = 9  # positions enter CAPT rounded to 1e-9 m: robots on a regular formation tie exactly, and two
# forms of one run whose positions differ by float rounding (1e-16 m) must break the tie alike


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
            chosen = (capt_assignment(np.round(xy, PLAN_DECIMALS), goals[open_goals]) if len(ids) and len(open_goals)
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
    generation, where their entries put them, and the goals theirs to share (module docstring); the key names
    that input."""
    table = state.table[b, q]
    ids = np.flatnonzero(generation_members(state, b, q))
    free = ~claimed_elsewhere(state, b, q, goals)
    default_holder = np.arange(len(goals))
    held_by_default = default_holder < len(table.stamp)
    free[held_by_default] &= table.known[default_holder[held_by_default]]  # robot g's goal g stays its own
    # while this robot has not heard of it
    robots = entry_hash(ids, 0.0, False, table.xy[ids])
    reserved = entry_hash(-2, 0.0, False, np.zeros(2), 0, np.flatnonzero(~free))
    key = int(np.bitwise_xor.reduce(robots) if len(ids) else 0) ^ int(np.bitwise_xor.reduce(reserved) if (~free).any() else 0)
    return ids, table.xy[ids], free, key


def whole_generation(state: ProtocolState) -> np.ndarray:
    """[B, Q] rows whose table holds every robot, the live ones by entries of the row's own generation."""
    table = state.table
    return (table.known & ((table.generation == state.generation[..., None]) | ~table.alive)).all(-1)


def generation_members(state: ProtocolState, b: int, q: int) -> np.ndarray:
    """[N] the robots row (b, q)'s table holds alive in the row's own generation."""
    table = state.table[b, q]
    return table.alive & (table.generation == state.generation[b, q])


def claimed_elsewhere(state: ProtocolState, b: int, q: int, goals: np.ndarray) -> np.ndarray:
    """[M] the goals (goals [M, 2], m) that row (b, q) leaves to the live robots of other generations its table
    holds (known, out of reach: each keeps what it claims), but for those a robot of its own generation stands
    on by its entry (within OCCUPIED_M: the claim was made before that robot got there)."""
    table = state.table[b, q]
    current = generation_members(state, b, q)
    claimed = table.claim[table.alive & ~current]
    claimed = claimed[(claimed >= 0) & (claimed < len(goals))]
    ids = np.flatnonzero(current)
    if len(claimed) and len(ids):
        standing = np.linalg.norm(goals[claimed][:, None] - table.xy[ids][None], axis=-1).min(axis=1) <= OCCUPIED_M
        claimed = claimed[~standing]
    reserved = np.zeros(len(goals), dtype=bool)
    reserved[claimed] = True
    return reserved


def plan_quiet_rows(spec: ProtocolSpec, state: ProtocolState, goals: np.ndarray, cache: PlanCache,
                    active: np.ndarray | None = None) -> None:
    """Rows whose table stood quiet `quiet_rounds` rounds plan (goals [B, M, 2], m); in place.

    A row's first plan of a goal list from a table that lacks an entry of some robot waits for
    `first_plan_quiet_rounds` quiet rounds instead (0.5 s; it drives on its provisional goal meanwhile): in a
    long group driving on provisional goals the flood stalled for a few rounds (a gap opening and closing, most
    likely), and with 3 rounds the parts on either side planned as if apart; the default holders sent robots
    to the other part's goals hundreds of metres away, and each meeting after started a generation
    (two_lines-1000: not covered at 90 s; docs/assignment.md). The wait lets the flood cross a gap that closes
    within it; a group that truly cannot hear the others plans 0.44 s later.

    A row's first plan of a new generation from a table that lacks an entry of that generation of some live robot
    waits for `generation_plan_quiet_rounds` quiet rounds (0.16 s) instead of `quiet_rounds`: with 3 rounds a
    robot that took up the generation at the edge of its group planned on 14 of 50 robots, drove off alone to a
    goal another robot held, and the scene took 3.1 x its decentralised bound (clusters-50 seed 8)."""
    waits = (spec.quiet_rounds, spec.first_plan_quiet_rounds, spec.generation_plan_quiet_rounds)
    if (state.quiet < min(waits)).all():
        return  # no table has stood quiet long enough (a robot whose table is still filling)
    if (state.quiet > max(waits)).all() and not state.heading_provisional.any():
        return  # every row planned on its table long ago and heads for its plan's goal (an idle robot)
    need = np.where(state.planned | state.table.known.all(-1), spec.quiet_rounds, spec.first_plan_quiet_rounds)
    need = np.where(state.plan_outdated & ~whole_generation(state), spec.generation_plan_quiet_rounds, need)
    due = ((state.quiet == need) | ((state.quiet >= need) & state.heading_provisional)) & (state.epoch >= 0)
    if active is not None:
        due &= active
    for b, q in zip(*np.nonzero(due)):
        ids, xy, free, key = plan_input(state, b, q, goals[b])
        state.plan_generation[b, q] = state.generation[b, q]
        state.plan_members[b, q] = len(ids)
        if state.planned[b, q] and key == state.plan_key[b, q]:
            continue
        plan_ids, plan_goals = cache.plan((int(state.epoch[b, q]), key), ids, xy, goals[b], free)
        own = np.searchsorted(plan_ids, state.ids[b, q])
        state.plan_goal[b, q] = plan_goals[own] if own < len(plan_ids) and plan_ids[own] == state.ids[b, q] else -1
        state.plan_key[b, q] = key
        state.planned[b, q] = True


def provisional_goals(state: ProtocolState, positions: np.ndarray, goals: np.ndarray, sense_radius: float,
                      rows: np.ndarray, cache: PlanCache) -> np.ndarray:
    """[B, Q] the provisional goal of rows `rows` [B, Q] bool (-1 elsewhere): CAPT of the robot and the robots
    it knows of, at most GROUP of them nearest, over the 2 GROUP goals nearest to it that no robot of another
    generation claims (goals [B, M, 2], m). It knows the live robots of its generation in its table, where their
    entries put them (the plan's input: once its group's table is whole, the provisional goal is the plan's
    goal), and the robots it senses within sense_radius (m) of positions [B, N, 2] that its table does not hold
    yet, where they stand. Rows of one input solve it once (`cache`)."""
    result = np.full(state.ids.shape, -1, dtype=np.int64)
    if not rows.any() or goals.shape[1] == 0:
        return result
    for b, q in zip(*np.nonzero(rows)):
        own = state.ids[b, q]
        table = state.table[b, q]
        members = generation_members(state, b, q)
        xy = table.xy.copy()
        sensed = np.linalg.norm(positions[b] - positions[b, own], axis=-1) <= sense_radius
        newcomers = sensed & ~table.known
        newcomers[own] |= not members[own]
        xy[newcomers] = positions[b, newcomers]
        members |= newcomers
        ids = np.flatnonzero(members)
        if len(ids) > GROUP:
            gap = np.linalg.norm(xy[ids] - xy[own], axis=-1)
            ids = np.sort(ids[np.lexsort((ids, gap))[:GROUP]])
        open_goals = np.flatnonzero(~claimed_elsewhere(state, b, q, goals[b]))
        if len(open_goals) > 2 * GROUP:
            gap = np.linalg.norm(goals[b, open_goals] - xy[own], axis=-1)
            open_goals = np.sort(open_goals[np.lexsort((open_goals, gap))[:2 * GROUP]])
        free = np.zeros(goals.shape[1], dtype=bool)
        free[open_goals] = True
        key = (int(state.epoch[b, q]), ids.tobytes(), xy[ids].tobytes(), open_goals.tobytes())
        plan_ids, plan_goals = cache.plan(key, ids, xy[ids], goals[b], free)
        result[b, q] = plan_goals[np.searchsorted(plan_ids, own)]
    return result
