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

import math

import numba
import numpy as np

from gpg_core.neighbors import TIE_M

GOAL_LINKS = 2  # links kept for robots standing at the goal a robot holds
GOAL_LINK_RADIUS = 0.5  # m from that goal


def links_of(positions: np.ndarray, ids: np.ndarray, k: int, comm_radius: float,
             targets: np.ndarray | None = None) -> np.ndarray:
    """[B, Q, k + GOAL_LINKS] L(n) of robots `ids` [B, Q]: their k nearest robots within comm_radius (m) of
    positions [B, N, 2], nearest first, then, with `targets` [B, Q, 2] (m; the goal each holds, nan for none),
    those of the GOAL_LINKS + k + 1 robots nearest the target within GOAL_LINK_RADIUS of it that stand within
    comm_radius of the robot and are not among the k, nearest the target first; -1 where fewer. A distance is
    sqrt(dx^2 + dy^2) and distances order by (round(d / TIE_M), id), as the filter's graph orders its
    neighbours (gpg_core.neighbors.tie_key), so one robot (robot_agent, B = Q = 1) and the rows of every robot
    (gpg-eval) pick the same links bit for bit; compiled, a robot's links cost a few us."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    if targets is None:
        targets = np.full(ids.shape + (2,), np.nan)
    targets = np.ascontiguousarray(np.broadcast_to(targets, ids.shape + (2,)), dtype=np.float64)
    return _links_rows(positions, ids, int(k), float(comm_radius), targets, GOAL_LINKS, GOAL_LINK_RADIUS, TIE_M)


@numba.njit(cache=True)
def _insert(keys, ids, count, limit, key, j):
    """Insert candidate j of sort key `key` into the first `count` entries of keys / ids (sorted by key, then
    id; at most `limit` kept); returns the new count."""
    slot = count
    while slot > 0 and (keys[slot - 1] > key or (keys[slot - 1] == key and ids[slot - 1] > j)):
        if slot < limit:
            keys[slot], ids[slot] = keys[slot - 1], ids[slot - 1]
        slot -= 1
    if slot < limit:
        keys[slot], ids[slot] = key, j
    return min(count + 1, limit)


@numba.njit(cache=True)
def _distance(x1, y1, x2, y2):
    """m between (x1, y1) and (x2, y2): sqrt(dx^2 + dy^2), bit for bit gpg_core.neighbors.planar_distance."""
    dx, dy = x1 - x2, y1 - y2
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True)
def _links_rows(positions, ids, k, comm_radius, targets, goal_links, goal_link_radius, tie_m):
    """links_of, row by row."""
    batch, rows = ids.shape
    robots = positions.shape[1]
    looked_at = goal_links + k + 1
    out = np.full((batch, rows, k + goal_links), -1, dtype=np.int64)
    near_key, near_id = np.empty(max(k, 1)), np.empty(max(k, 1), dtype=np.int64)
    goal_key, goal_id = np.empty(looked_at), np.empty(looked_at, dtype=np.int64)
    for b in range(batch):
        for q in range(rows):
            own = ids[b, q]
            ox, oy = positions[b, own, 0], positions[b, own, 1]
            near = 0
            for j in range(robots):
                d = _distance(ox, oy, positions[b, j, 0], positions[b, j, 1])
                if j != own and d <= comm_radius:
                    near = _insert(near_key, near_id, near, k, np.rint(d / tie_m), j)
            out[b, q, :near] = near_id[:near]
            tx, ty = targets[b, q, 0], targets[b, q, 1]
            if not (math.isfinite(tx) and math.isfinite(ty)):
                continue
            found = 0
            for j in range(robots):
                d = _distance(tx, ty, positions[b, j, 0], positions[b, j, 1])
                if d <= goal_link_radius:
                    found = _insert(goal_key, goal_id, found, looked_at, np.rint(d / tie_m), j)
            taken = 0
            for s in range(found):
                j = goal_id[s]
                listed = False
                for t in range(near):
                    listed |= near_id[t] == j
                if (taken < goal_links and j != own and not listed
                        and _distance(ox, oy, positions[b, j, 0], positions[b, j, 1]) <= comm_radius):
                    out[b, q, k + taken] = j
                    taken += 1
    return out


def possible_listeners(own_id: int, positions: np.ndarray, k: int, comm_radius: float, sense_radius: float) -> list[int]:
    """Robots that may have robot `own_id` among their k nearest within `comm_radius`, from the robots it senses
    (positions [N, 2], m): j within comm_radius of it with fewer than k sensed robots nearer to j than it is.
    Robots it cannot sense are only ever missing from that count, so the list holds every robot that names it."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    return [int(j) for j in _possible_listeners(int(own_id), positions, int(k), float(comm_radius),
                                                float(sense_radius))]


@numba.njit(cache=True)
def _possible_listeners(own, positions, k, comm_radius, sense_radius):
    """possible_listeners' ids, ascending: for each sensed j within comm_radius, the sensed robots other than j
    strictly nearer to j than `own` is, fewer than k."""
    robots = positions.shape[0]
    ox, oy = positions[own, 0], positions[own, 1]
    gap = np.empty(robots)
    for j in range(robots):
        gap[j] = _distance(positions[j, 0], positions[j, 1], ox, oy)
    out = np.empty(robots, dtype=np.int64)
    count = 0
    for j in range(robots):
        if j == own or gap[j] > sense_radius or gap[j] > comm_radius:
            continue
        nearer = -1  # j itself is counted below (distance 0), as it is one of the sensed
        for i in range(robots):
            if i != own and gap[i] <= sense_radius:
                if _distance(positions[j, 0], positions[j, 1], positions[i, 0], positions[i, 1]) < gap[j]:
                    nearer += 1
        if nearer < k:
            out[count] = j
            count += 1
    return out[:count]
