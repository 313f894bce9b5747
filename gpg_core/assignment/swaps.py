"""Decentralised goal assignment by pairwise swaps (beyond the paper; D-CAPT-like).

Goal selection `assigned` gives every robot one goal of its own, shown first in
its observation. Robot n starts with goal n of the goal list (any one-to-one
start would do) and, once per control step, may swap goals with one graph
neighbour. A swap of robots n and j lowers the sum of squared distances of
CAPT's assignment by

    gain_nj = |x_n - g_n|^2 + |x_j - g_j|^2 - |x_n - g_j|^2 - |x_j - g_n|^2
            = 2 (x_n - x_j) . (g_j - g_n)                          [m^2]

(x: positions, g_n: the goal robot n holds). Robot n's swap partners are
C(n) = N_s(n) + {j : n in N_s(j)}: N_s(n) its SWAP_NEIGHBOURS nearest robots within
the communication radius (the swap graph, wider than the filter's), and the
robots that have it among theirs (`swap_candidates`; every first-round message
lists its sender's N_s, so n learns who lists it). Each step, robot n hears
the goals and the N_s lists of C(n) (first exchange round), proposes its partner
in the greedy matching of the swaps it can see among itself and C(n), gains above
SWAP_MIN_GAIN (`proposals`), and hears the proposal of the one it proposed
(second round). Robots n and j swap when each proposed the other, so proposals
form a matching, every goal keeps exactly one holder and the summed squared
distance only falls. A
swap-stable assignment is locally CAPT-optimal: no pair of candidates would
gain SWAP_MIN_GAIN by trading. The k-nearest graph is directed: with N_s(n)
alone a robot never traded with one that lists it but is not among its own
nearest. On the dense scenes (gpg_core.dense_scenes, 100 robots, 3 seeds) the
shipped single-integrator policy took a median 2.05 x CAPT (worst 5.0 x)
swapping with its 3 graph neighbours; with C(n) of the 3, 1.58 x (worst 2.2 x);
with the swap graph of 10 and the margin, 1.25 x (worst 2.02 x).

Everything is numpy over [B, Q] rows, so `gpg-eval` and training (all rows at
once) and `RobotController` (one row, neighbours' goals from messages) run the
same code.
"""
from __future__ import annotations

import functools

import numpy as np

from gpg_core.assignment.custody import (CUSTODY_MOVE_WEIGHT, NO_CUSTODY, custody_move_gain, custody_pair_gain,
                                         pair_outcome)
from gpg_core.neighbors import gather_rows

SWAP_NEIGHBOURS = 10  # k of the swap graph: robot n's own swap partners are its 10 nearest within the
# communication radius (the filter's graph has 3). Dense scenes, the previous single-integrator weights: with 3
# (margin 0.3 m^2) a median 1.54 x CAPT (worst 2.02), with 6 (no margin) 1.34 (2.19), with 10 (margin) 1.25
# (2.02); formations unchanged (1.003)
SWAP_MIN_GAIN = 0.3  # m^2: the least gain a swap must bring. With any gain (1e-9), two robots side by side
# between two goals traded them back and forth every step for 2 s (each step's motion flipped the sign of a
# gain near 0), and the last of them covered uniform-100-s0 at 2.32 x CAPT instead of 2.02 x
NO_GOAL = -1  # a robot known to hold no goal (a spare: more robots than goals)
UNKNOWN = -2  # a robot whose goal this robot has not heard (per-robot form only)
STANDBY_DISTANCE = 1.2  # m from its nearest goal within which a spare stands by: farther out, it stood where the
# swarm had left it, out of reach of the messages that tell of a dead robot's goal (110 robots / 100 goals, 10
# robots stopped: 0.900 covered); within 0.5-0.8 m of a goal it kept that goal's holder short of it
SPARE_CLEARANCE = 0.4  # m: the least distance from a goal at which a spare stands (two robot diameters). A spare
# that started 0.11 m from a goal and stood there kept its holder at 0.09-0.11 m, on and off the goal for good
# (110 robots / 100 goals, gaussian seed 61: 0.99 covered after 60 s)


def initial_goals(rows: np.ndarray, goal_count: int | None = None) -> np.ndarray:
    """Robot n starts with goal n (-1 where n >= goal_count: no goal of its own)."""
    rows = np.asarray(rows, dtype=np.int64)
    return rows.copy() if goal_count is None else held_goals(rows, goal_count)


def held_goals(assigned: np.ndarray, goal_count: int) -> np.ndarray:
    """Goal ids as held against a list of `goal_count` goals: ids past its end mean no goal (NO_GOAL)."""
    return np.where(assigned < goal_count, assigned, NO_GOAL)


def swap_candidates(positions: np.ndarray, index: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C(n) = N_s(n) + {j : n in N_s(j)} of every robot, nearest first (ties: lower id).

    Args:
        positions: [B, N, 2] robot positions, m.
        index, valid: [B, N, k] the swap neighbours N_s(n) of every robot (the swap graph's GraphShift index,
            weight > 0).
    Returns:
        (candidates [B, N, C] int64, valid [B, N, C] bool), C the largest |C(n)| (at least 1).
    """
    batch, num_robots, _ = index.shape
    b, n, slot = np.nonzero(valid)
    j = index[b, n, slot]
    keys = np.unique(((np.concatenate([b, b]) * num_robots + np.concatenate([n, j])) * num_robots
                      + np.concatenate([j, n])))
    b, n, j = keys // (num_robots * num_robots), (keys // num_robots) % num_robots, keys % num_robots
    distance = candidate_distance(positions[b, n], positions[b, j])
    order = np.lexsort((j, distance, n, b))
    b, n, j = b[order], n[order], j[order]
    group = b * num_robots + n
    starts = np.searchsorted(group, group, side="left")
    rank = np.arange(len(group)) - starts
    width = int(rank.max()) + 1 if len(rank) else 1
    candidates = np.zeros((batch, num_robots, width), dtype=np.int64)
    present = np.zeros((batch, num_robots, width), dtype=bool)
    candidates[b, n, rank], present[b, n, rank] = j, True
    return candidates, present


def candidate_distance(own_xy: np.ndarray, other_xy: np.ndarray) -> np.ndarray:
    """Squared distance (m^2) that orders swap candidates, over the last axis; one formula for the batched
    and the per-robot form, so both order equal distances alike."""
    return ((own_xy - other_xy) ** 2).sum(-1)


def robot_candidates(own_id: int, positions: np.ndarray, neighbours, listeners) -> list[int]:
    """One robot's C(n): its swap `neighbours` N_s(n) and the `listeners` that list it, nearest first (ties:
    lower id)."""
    ids = sorted(set(int(j) for j in neighbours) | set(int(j) for j in listeners))
    own_xy = positions[own_id]
    return sorted(ids, key=lambda j: (float(candidate_distance(own_xy, positions[j])), j))


def possible_listeners(own_id: int, positions: np.ndarray, k: int, comm_radius: float, sense_radius: float) -> list[int]:
    """Robots that may have robot `own_id` among their k nearest within `comm_radius` (a superset of
    {j : own_id in N_s(j)} for k = swap_k), from the robots it senses alone: j within comm_radius of it with fewer than k
    sensed robots nearer to j than it is. Robots it cannot sense are only ever missing from the count,
    so no robot that lists it is left out. Their first-round messages say whether they do."""
    own_xy = positions[own_id]
    gap = np.linalg.norm(positions - own_xy, axis=-1)
    sensed = np.flatnonzero(gap <= sense_radius)
    sensed = sensed[sensed != own_id]
    near = sensed[gap[sensed] <= comm_radius]
    between = np.linalg.norm(positions[near][:, None] - positions[sensed][None], axis=-1)  # [near, sensed]
    nearer = (between < gap[near][:, None]).sum(axis=1) - 1  # less each robot itself (distance 0)
    return [int(j) for j in near[nearer < k]]


def pair_gain(own_xy: np.ndarray, their_xy: np.ndarray, own_goal_xy: np.ndarray, their_goal_xy: np.ndarray,
              mine: np.ndarray, theirs: np.ndarray) -> np.ndarray:
    """Gain (m^2) in the summed squared distance of robots a (own) and b (their) trading goals, elementwise.

    Both hold goals: 2 (x_a - x_b) . (g_b - g_a). Only a holds one (b is a spare, its cost counts 0): a hands
    it over, |x_a - g_a|^2 - |x_b - g_a|^2. Only b holds one: |x_b - g_b|^2 - |x_a - g_b|^2. The same bits
    for (a, b) and (b, a), so every robot that weighs a pair weighs it alike. `mine`, `theirs`: whether a, b
    hold a goal (the goal positions of a non-holder are ignored)."""
    traded = 2.0 * ((own_xy - their_xy) * (their_goal_xy - own_goal_xy)).sum(-1)
    given = ((own_xy - own_goal_xy) ** 2).sum(-1) - ((their_xy - own_goal_xy) ** 2).sum(-1)
    taken = ((their_xy - their_goal_xy) ** 2).sum(-1) - ((own_xy - their_goal_xy) ** 2).sum(-1)
    return np.where(mine & theirs, traded, np.where(mine, given, taken))


def proposals(positions: np.ndarray, goals: np.ndarray, held: np.ndarray, candidates: np.ndarray,
              candidate_valid: np.ndarray, listed: np.ndarray | None = None, listed_valid: np.ndarray | None = None,
              rows: np.ndarray | None = None, min_gain: float = SWAP_MIN_GAIN,
              kept: np.ndarray | None = None) -> np.ndarray:
    """Each robot's swap proposal: its partner in the greedy matching of the swaps it can see, -1 for none.

    Robot n sees the view V(n) = {n} + C(n) and the pairs in it that could trade: n with each candidate,
    and two candidates a, b where one lists the other (b in N_s(a) or a in N_s(b), from their first-round
    messages: then each is among the other's candidates). Every pair gaining more than `min_gain`
    (`pair_gain`) is an edge; the greedy matching takes the edges in the order of their gain (ties: the
    lower id pair) and skips those touching a robot already matched. Robot n proposes its partner in that
    matching of its view. A pair that gains most at both its robots (the mutual best) is matched in every
    view that holds it, so those pairs always propose each other; the matching also pairs robots whose
    best partner is taken, where each proposing its best alone would have lost the step. With the
    listed neighbours unknown (`listed` None) the view holds n's own pairs only: n proposes the candidate
    it gains most with. With `kept` (free goals in custody, more goals than robots), a pair of holders of
    which one keeps a goal weighs its pool (gpg_core.assignment.custody) and may trade custody alone, below
    every swap that gains. On the dense scenes (gpg_core.dense_scenes, 100 robots, the 15 scenes of
    scenarios/dense_n100 and 25 of seeds 40-44, the single-integrator weights trained with the mutual-best
    rule) this took the median from 1.325 to 1.263 x CAPT and from 1.312 to 1.264, the worst from 2.10 to 1.93
    and from uncovered (one robot parked 0.155 m off its goal) to 1.83.

    Args:
        positions: [B, N, 2] robot positions, m.
        goals: [B, G, 2] goal list, m.
        held: [B, N] goal each robot holds (NO_GOAL: none; UNKNOWN: not heard by the caller).
        candidates, candidate_valid: [B, Q, W] the candidates C(n) of robots `rows`.
        listed, listed_valid: [B, N, k] every robot's swap neighbours N_s as the caller heard them (None: unknown).
        rows: [Q] the proposing robots (default all N).
        min_gain: least gain (m^2) worth a swap.
        kept: [B, N] the free goal each robot keeps (NO_CUSTODY: none; None: no robot keeps one).
    Returns:
        [B, Q] int64 candidate id or -1.
    """
    batch, num_robots, _ = positions.shape
    rows = np.arange(num_robots) if rows is None else np.asarray(rows, dtype=np.int64)
    own = np.broadcast_to(rows[None, :, None], (batch, len(rows), 1))
    view = np.concatenate([own, np.where(candidate_valid, candidates, 0)], -1)  # B x Q x V, the robot itself first
    present = np.concatenate([np.ones_like(own, dtype=bool), candidate_valid & (candidates != own)], -1)
    goal = np.take_along_axis(held, view.reshape(batch, -1), 1).reshape(view.shape)
    known = present & (goal >= NO_GOAL)
    holds = goal >= 0
    xy, goal_xy = gather_rows(positions, view), gather_rows(goals, np.maximum(goal, 0))
    gain = pair_gain(xy[:, :, :, None], xy[:, :, None], goal_xy[:, :, :, None], goal_xy[:, :, None],
                     holds[..., :, None], holds[..., None, :])  # B x Q x V x V
    custody_move = np.zeros(gain.shape, dtype=bool)
    if kept is not None and (kept >= 0).any():
        gain, custody_move = _with_custody(gain, view, xy, goals, holds, goal_xy, kept, min_gain)
    linked = np.zeros(gain.shape, dtype=bool)
    linked[..., 0, 1:] = linked[..., 1:, 0] = True
    if listed is not None:
        their_list = gather_rows(listed, view)  # B x Q x V x k
        their_valid = gather_rows(listed_valid, view)
        names = ((their_list[:, :, :, None, :] == view[:, :, None, :, None]) & their_valid[:, :, :, None, :]).any(-1)
        linked |= names | names.swapaxes(-1, -2)
    edge = (linked & known[..., :, None] & known[..., None, :] & (holds[..., :, None] | holds[..., None, :])
            & (view[..., :, None] != view[..., None, :]) & ((gain > min_gain) | custody_move))
    return _greedy_partner(view, gain, edge)


def _with_custody(gain, view, xy, goals, holds, goal_xy, kept, min_gain):
    """(gain, custody_move) [B, Q, V, V]: `gain` of pairs of holders of which one keeps a free goal replaced by
    their pool's gain (custody.custody_pair_gain), or, where that is no swap but a custody-only trade brings
    the kept goals nearer by more than min_gain (custody_move), by that trade's rank: its gain times
    CUSTODY_MOVE_WEIGHT, below min_gain and so below every swap."""
    kept_in_view = np.take_along_axis(kept, view.reshape(view.shape[0], -1), 1).reshape(view.shape)
    keeps, kept_xy = kept_in_view >= 0, gather_rows(goals, np.maximum(kept_in_view, 0))
    a, b = (slice(None), slice(None), slice(None), None), (slice(None), slice(None), None)
    pooled = holds[..., :, None] & holds[..., None, :] & (keeps[..., :, None] | keeps[..., None, :])
    swap = custody_pair_gain(xy[a], xy[b], goal_xy[a], goal_xy[b], kept_xy[a], kept_xy[b], keeps[..., :, None],
                             keeps[..., None, :])
    move = custody_move_gain(xy[a], xy[b], kept_xy[a], kept_xy[b], keeps[..., :, None], keeps[..., None, :])
    custody_move = pooled & (swap <= min_gain) & (move > min_gain)
    rank = np.minimum(move * CUSTODY_MOVE_WEIGHT, 0.5 * min_gain)
    return np.where(pooled, np.where(custody_move, rank, swap), gain), custody_move


@functools.lru_cache(maxsize=None)
def _upper_pairs(size: int) -> tuple[np.ndarray, np.ndarray]:
    """np.triu_indices(size, 1), read-only, once per view size (it cost a robot 0.1 ms a step)."""
    upper = np.triu_indices(size, 1)
    for index in upper:
        index.setflags(write=False)
    return upper


def _greedy_partner(view: np.ndarray, gain: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """[B, Q] the partner of each view's first robot in the greedy matching of `edge` [B, Q, V, V] (symmetric)
    by `gain` (ties: lower ids), -1 for none. Greedy = repeatedly matching the locally dominant edges (the
    first in the order at both ends) of the robots still free; each pass matches at least the first edge
    left, so V / 2 passes suffice."""
    size = view.shape[-1]
    upper_a, upper_b = _upper_pairs(size)
    low = np.minimum(view[..., upper_a], view[..., upper_b])
    high = np.maximum(view[..., upper_a], view[..., upper_b])
    pair_gain_up = np.where(edge[..., upper_a, upper_b], gain[..., upper_a, upper_b], -np.inf)
    order = np.lexsort((high, low, -pair_gain_up), axis=-1)
    rank_up = np.empty_like(order)
    np.put_along_axis(rank_up, order, np.arange(order.shape[-1]), -1)
    never = order.shape[-1]  # rank of no edge
    rank = np.full(gain.shape, never, dtype=np.int64)
    rank[..., upper_a, upper_b] = np.where(edge[..., upper_a, upper_b], rank_up, never)
    rank[..., upper_b, upper_a] = rank[..., upper_a, upper_b]
    free = np.ones(view.shape, dtype=bool)
    partner = np.full(view.shape[:-1], -1, dtype=np.int64)
    for _ in range(size // 2 + 1):
        open_rank = np.where(free[..., :, None] & free[..., None, :], rank, never)
        first = open_rank.min(-1)  # B x Q x V: each free robot's first open edge
        dominant = (open_rank < never) & (open_rank == first[..., :, None]) & (open_rank == first[..., None, :])
        if not dominant.any():
            break
        own_match = dominant[..., 0, :]
        matched = own_match.any(-1)
        partner = np.where(matched, np.take_along_axis(view, own_match.argmax(-1)[..., None], -1)[..., 0], partner)
        free &= ~dominant.any(-1)
    return partner


def standby_points(own_xy: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """[B, Q, 2] where spares at own_xy [B, Q, 2] (m) stand by: where they are when within STANDBY_DISTANCE of
    their nearest goal [B, G, 2], else on the way to it, STANDBY_DISTANCE short of it (near the swarm's
    work, so they hear of goals left free); and never within SPARE_CLEARANCE of it: a spare nearer than that
    steps back from it along the line from the goal through itself, out of its holder's way."""
    offset = goals[:, None] - own_xy[:, :, None]  # B x Q x G x 2
    distance = np.linalg.norm(offset, axis=-1)
    nearest = np.argmin(distance, axis=-1)[..., None]
    toward = np.take_along_axis(offset, nearest[..., None], 2)[:, :, 0]
    gap = np.take_along_axis(distance, nearest, 2)
    away = np.where(gap > 1e-9, -toward / np.maximum(gap, 1e-9), np.array([1.0, 0.0]))  # unit vector, goal -> spare
    cleared = own_xy + away * (SPARE_CLEARANCE - gap)
    return np.where(gap < SPARE_CLEARANCE, cleared,
                    own_xy + toward * np.maximum(0.0, 1.0 - STANDBY_DISTANCE / np.maximum(gap, 1e-9)))


def swapped(own_goal: int, own_id: int, partner: int, partner_goal: int, partner_proposal: int) -> int:
    """One robot's goal after the step: its partner's when the two proposed each other."""
    return partner_goal if partner >= 0 and partner_proposal == own_id and partner_goal >= NO_GOAL else own_goal


def mutual_partners(proposal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(partner [B, N], mutual [B, N]) of [B, N] `proposal`: each robot's proposed partner (0 where none) and
    whether that partner proposed it back."""
    partner = np.maximum(proposal, 0)
    mutual = (proposal >= 0) & (np.take_along_axis(proposal, partner, 1) == np.arange(proposal.shape[1])[None])
    return partner, mutual


def apply_swaps(held: np.ndarray, proposal: np.ndarray) -> np.ndarray:
    """[B, N] goals after every mutual proposal of [B, N] `proposal` is carried out."""
    partner, mutual = mutual_partners(proposal)
    return np.where(mutual, np.take_along_axis(held, partner, 1), held)


def keeps_contested_goal(own_id: int, own_xy: np.ndarray, rival_ids, rival_xys: np.ndarray, goal_xy: np.ndarray) -> bool:
    """Whether a robot keeps a goal that graph neighbours `rival_ids` hold too.

    Never the case with every message delivered (each goal has one holder); after
    lost messages, the holder nearest the goal keeps it (ties: the lower id). Every
    holder decides from the same positions, so exactly one keeps it.
    """
    own = (float(np.linalg.norm(own_xy - goal_xy)), own_id)
    return all(own < (float(np.linalg.norm(xy - goal_xy)), int(j)) for j, xy in zip(rival_ids, rival_xys))


def replacement_goal(own_xy: np.ndarray, goals: np.ndarray, held_nearby: set[int], others_xy: np.ndarray,
                     hold_radius: float) -> int:
    """The goal a robot takes after yielding a contested one (-1: none left that it knows to be free):
    the nearest goal that no neighbour holds and no other sensed robot (`others_xy`, m) stands on
    within `hold_radius` (m).
    """
    free = np.ones(len(goals), dtype=bool)
    free[[g for g in held_nearby if 0 <= g < len(goals)]] = False
    if len(others_xy):
        standing = np.linalg.norm(goals[:, None] - others_xy[None], axis=-1).min(axis=1) <= hold_radius
        free &= ~standing
    if not free.any():
        return -1
    distance = np.where(free, np.linalg.norm(goals - own_xy, axis=-1), np.inf)
    return int(np.argmin(distance))
