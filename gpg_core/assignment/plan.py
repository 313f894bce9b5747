"""A robot's goal: CAPT's assignment of the robots its table holds alive, and what it heads for until it has one.

Plan. The robots alive in a quiet table (gpg_core.assignment.protocol), in the
order of their ids, and the goal list take CAPT's assignment, argmin over
one-to-one pairings of sum |x_j - g_phi(j)|^2 (gpg_core.capt.capt_assignment,
rectangular when their count differs from the goals'); the robot holds its own
row's goal, or none (a spare). The positions are those of the entries, where each
robot stood when it joined the goal list, so in a group that started connected
the plan is CAPT's own; a robot's plan changes only when its table does.

Before its first plan of a goal list a robot heads for its goal in the CAPT of
itself and the robots it senses (at most GROUP nearest) over the goals nearest
to it: a plan of what it can see, remade each step (`provisional_goals`), that
sends neighbours to distinct goals near them while the flood runs.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np

from gpg_core.assignment.protocol import ProtocolSpec, ProtocolState
from gpg_core.capt import capt_assignment
from gpg_core.neighbors import nearest_within

GROUP = 12  # robots of a provisional plan: the robot and its nearest sensed
CACHED_PLANS = 64


class PlanCache:
    """Plans by (epoch, digest): rows with one table solve it once. A plan is (ids [K], goal of each [K])."""

    def __init__(self, limit: int = CACHED_PLANS):
        self.limit = limit
        self._plans: OrderedDict = OrderedDict()
        self.solved = 0  # plans solved (not taken from the cache)

    def plan(self, epoch: int, digest: int, ids: np.ndarray, xy: np.ndarray, goals: np.ndarray) -> tuple:
        key = (int(epoch), int(digest))
        plan = self._plans.get(key)
        if plan is None:
            plan = (ids, capt_assignment(xy, goals) if len(ids) else np.zeros(0, dtype=np.int64))
            self._plans[key] = plan
            self.solved += 1
            if len(self._plans) > self.limit:
                self._plans.popitem(last=False)
        else:
            self._plans.move_to_end(key)
        return plan


def plan_quiet_rows(spec: ProtocolSpec, state: ProtocolState, goals: np.ndarray, cache: PlanCache,
                    active: np.ndarray | None = None) -> None:
    """Rows whose table stood quiet `quiet_rounds` rounds and changed since their last plan plan again
    (goals [B, M, 2], m); in place."""
    due = (state.quiet >= spec.quiet_rounds) & (state.digest != state.plan_digest) & (state.epoch >= 0)
    if active is not None:
        due &= active
    for b, q in zip(*np.nonzero(due)):
        alive = np.isfinite(state.stamp[b, q]) & ~state.gone[b, q]
        ids = np.flatnonzero(alive)
        plan_ids, plan_goals = cache.plan(state.epoch[b, q], state.digest[b, q], ids, state.xy[b, q, ids], goals[b])
        own = np.searchsorted(plan_ids, state.ids[b, q])
        state.plan_goal[b, q] = plan_goals[own] if own < len(plan_ids) and plan_ids[own] == state.ids[b, q] else -1
        state.plan_digest[b, q] = state.digest[b, q]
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
