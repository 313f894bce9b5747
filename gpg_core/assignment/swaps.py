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
the goals of C(n) (first exchange round), proposes the candidate with the
largest gain above SWAP_MIN_GAIN (ties: the nearest, then the lower id), and
hears the proposal of the one it proposed (second round). Robots n and j
swap when each proposed the other, so proposals form a matching, every goal
keeps exactly one holder and the summed squared distance only falls. A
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

import numpy as np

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


def proposals(positions: np.ndarray, goals: np.ndarray, held: np.ndarray, neighbours: np.ndarray,
              neighbour_valid: np.ndarray, rows: np.ndarray | None = None, min_gain: float = SWAP_MIN_GAIN) -> np.ndarray:
    """Each robot's swap proposal: the neighbour it would trade goals with, -1 for none.

    A robot holding no goal (a spare) counts 0 for its cost, so a holder hands its goal to a spare
    candidate that is nearer to it (gain |x_n - g_n|^2 - |x_j - g_n|^2): the summed squared distance of
    the robots that hold goals, which the rectangular CAPT assignment minimises, only falls.

    Args:
        positions: [B, N, 2] robot positions, m.
        goals: [B, G, 2] goal list, m.
        held: [B, N] goal each robot holds (NO_GOAL: none; UNKNOWN: not heard by the caller).
        neighbours: [B, Q, k] graph neighbour ids of robots `rows`.
        neighbour_valid: [B, Q, k] which of those are real neighbours.
        rows: [Q] the proposing robots (default all N).
        min_gain: least gain (m^2) worth a swap.
    Returns:
        [B, Q] int64 neighbour id or -1.
    """
    batch, num_robots, _ = positions.shape
    rows = np.arange(num_robots) if rows is None else np.asarray(rows, dtype=np.int64)
    own_goal = held[:, rows]  # B x Q
    safe_neighbours = np.where(neighbour_valid, neighbours, 0)
    their_goal = np.take_along_axis(held, safe_neighbours.reshape(batch, -1), 1).reshape(safe_neighbours.shape)
    mine = own_goal[..., None] >= 0  # B x Q x 1
    theirs = their_goal >= 0
    usable = (neighbour_valid & (their_goal >= NO_GOAL) & (own_goal[..., None] >= NO_GOAL) & (mine | theirs)
              & (safe_neighbours != rows[None, :, None]))
    own_xy = positions[:, rows]  # B x Q x 2
    their_xy = gather_rows(positions, safe_neighbours)  # B x Q x k x 2
    their_goal_xy = gather_rows(goals, np.maximum(their_goal, 0))  # unusable entries are masked below
    own_goal_xy = gather_rows(goals, np.maximum(own_goal, 0)[..., None])  # B x Q x 1 x 2
    traded = 2.0 * ((own_xy[:, :, None] - their_xy) * (their_goal_xy - own_goal_xy)).sum(-1)
    given = ((own_xy[:, :, None] - own_goal_xy) ** 2).sum(-1) - ((their_xy - own_goal_xy) ** 2).sum(-1)
    taken = ((their_xy - their_goal_xy) ** 2).sum(-1) - ((own_xy[:, :, None] - their_goal_xy) ** 2).sum(-1)
    gain = np.where(mine & theirs, traded, np.where(mine, given, taken))
    gain = np.where(usable, gain, -np.inf)
    best = np.argmax(gain, axis=-1)  # first maximum: the nearest of equal gains
    best_gain = np.take_along_axis(gain, best[..., None], -1)[..., 0]
    partner = np.take_along_axis(safe_neighbours, best[..., None], -1)[..., 0]
    return np.where(best_gain > min_gain, partner, -1)


def standby_points(own_xy: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """[B, Q, 2] where spares at own_xy [B, Q, 2] (m) stand by: where they are when within STANDBY_DISTANCE of
    their nearest goal [B, G, 2], else on the way to it, STANDBY_DISTANCE short of it (near the swarm's
    work, so they hear of goals left free, and off every goal)."""
    offset = goals[:, None] - own_xy[:, :, None]  # B x Q x G x 2
    distance = np.linalg.norm(offset, axis=-1)
    nearest = np.argmin(distance, axis=-1)[..., None]
    toward = np.take_along_axis(offset, nearest[..., None], 2)[:, :, 0]
    gap = np.take_along_axis(distance, nearest, 2)
    return own_xy + toward * np.maximum(0.0, 1.0 - STANDBY_DISTANCE / np.maximum(gap, 1e-9))


def swapped(own_goal: int, own_id: int, partner: int, partner_goal: int, partner_proposal: int) -> int:
    """One robot's goal after the step: its partner's when the two proposed each other."""
    return partner_goal if partner >= 0 and partner_proposal == own_id and partner_goal >= NO_GOAL else own_goal


def apply_swaps(held: np.ndarray, proposal: np.ndarray) -> np.ndarray:
    """[B, N] goals after every mutual proposal of [B, N] `proposal` is carried out."""
    batch = np.arange(held.shape[0])[:, None]
    partner = np.maximum(proposal, 0)
    mutual = (proposal >= 0) & (np.take_along_axis(proposal, partner, 1) == np.arange(held.shape[1])[None])
    return np.where(mutual, held[batch, partner], held)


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
