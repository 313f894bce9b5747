"""Whom a robot listens to in the assignment protocol.

Robot n's links L(n) are its `k` nearest robots within the communication
radius, and the GOAL_LINKS robots nearest to the goal it holds among those that
stand within GOAL_LINK_RADIUS of it: two robots that head for one goal (groups
that planned apart) hear each other once they meet there, however many others
stand nearer. A message from j is used by n when either names the other (j in L(n),
or n in L(j), which j's message lists), so the links are symmetric and a robot
on the edge of a group, which no one counts among its nearest, is still heard.
A runtime receives the messages of L(n) and of every robot that may name n
(`possible_listeners`, from what n senses), and the protocol keeps those of its
links.
"""
from __future__ import annotations

import numpy as np

from gpg_core.neighbors import nearest_within

GOAL_LINKS = 2  # links kept for robots standing at the goal a robot holds
GOAL_LINK_RADIUS = 0.5  # m from that goal


def links_of(positions: np.ndarray, ids: np.ndarray, k: int, comm_radius: float,
             targets: np.ndarray | None = None) -> np.ndarray:
    """[B, Q, k + GOAL_LINKS] L(n) of robots `ids` [B, Q]: their k nearest robots within comm_radius (m) of
    positions [B, N, 2], nearest first (ties: lower id), then, with `targets` [B, Q, 2] (m; the goal each
    holds, nan for none), those of the robots within GOAL_LINK_RADIUS of it and within comm_radius of the robot
    that are not among the k, nearest the target first; -1 where fewer."""
    rows = ids.shape[1]
    own = np.take_along_axis(positions, ids[..., None], 1)
    if rows == positions.shape[1] and (ids == np.arange(rows)).all():
        near = nearest_within(own, positions, k, comm_radius, exclude=np.arange(rows))
        nearest = np.where(near.valid, near.index, -1)
    else:  # rows of other ids (one robot: B = Q = 1)
        near = nearest_within(own, positions, k + 1, comm_radius)
        valid = near.valid & (near.index != ids[..., None])
        order = np.argsort(~valid, axis=-1, kind="stable")[..., :k]
        nearest = np.where(np.take_along_axis(valid, order, -1), np.take_along_axis(near.index, order, -1), -1)
        nearest = np.concatenate([nearest, np.full(nearest.shape[:2] + (k - nearest.shape[2],), -1)], -1)
    extra = np.full(ids.shape + (GOAL_LINKS,), -1, dtype=np.int64)
    if targets is not None and np.isfinite(targets).any():
        nowhere = np.where(np.isfinite(targets), targets, 1e12)  # rows that hold no goal match no robot
        at_goal = nearest_within(nowhere, positions, GOAL_LINKS + k + 1, GOAL_LINK_RADIUS)
        reach = np.linalg.norm(_gather(positions, at_goal.index) - own[:, :, None], axis=-1)
        fresh = (at_goal.valid & (reach <= comm_radius) & (at_goal.index != ids[..., None])
                 & ~(at_goal.index[..., :, None] == nearest[..., None, :]).any(-1))
        order = np.argsort(~fresh, axis=-1, kind="stable")[..., :GOAL_LINKS]
        extra = np.where(np.take_along_axis(fresh, order, -1), np.take_along_axis(at_goal.index, order, -1), -1)
    return np.concatenate([nearest, extra], -1)


def _gather(positions: np.ndarray, index: np.ndarray) -> np.ndarray:
    """positions [B, N, 2] at index [B, Q, K] -> [B, Q, K, 2]."""
    batch = np.arange(positions.shape[0])[:, None, None]
    return positions[batch, index]


def possible_listeners(own_id: int, positions: np.ndarray, k: int, comm_radius: float, sense_radius: float) -> list[int]:
    """Robots that may have robot `own_id` among their k nearest within `comm_radius`, from the robots it senses
    (positions [N, 2], m): j within comm_radius of it with fewer than k sensed robots nearer to j than it is.
    Robots it cannot sense are only ever missing from that count, so the list holds every robot that names it."""
    own_xy = positions[own_id]
    gap = np.linalg.norm(positions - own_xy, axis=-1)
    sensed = np.flatnonzero(gap <= sense_radius)
    sensed = sensed[sensed != own_id]
    near = sensed[gap[sensed] <= comm_radius]
    between = np.linalg.norm(positions[near][:, None] - positions[sensed][None], axis=-1)  # [near, sensed]
    nearer = (between < gap[near][:, None]).sum(axis=1) - 1  # less each robot itself (distance 0)
    return [int(j) for j in near[nearer < k]]
