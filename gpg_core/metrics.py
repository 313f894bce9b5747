"""Run metrics in numpy, sparse so they hold at N = 1000.

coverage: the share of goals matched to distinct robots within the goal radius
(a maximum bipartite matching on the robot-goal pairs closer than the radius),
so that one robot sitting between two goals covers only one of them; out of
min(robots, goals), so spare robots or free goals do not count against a run.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from scipy.spatial import cKDTree


def coverage(positions: np.ndarray, goals: np.ndarray, goal_radius: float) -> float:
    """Share of min(N, G) covered by distinct robots [N, 2] within goal_radius (m) of goals [G, 2]: with
    fewer robots than goals a run is complete when every robot stands on a goal of its own."""
    pairs = cKDTree(goals).query_ball_point(positions, r=goal_radius, return_sorted=False)
    rows = np.repeat(np.arange(len(pairs)), [len(p) for p in pairs])
    if rows.size == 0:
        return 0.0
    cols = np.concatenate([np.asarray(p, dtype=np.int64) for p in pairs])
    graph = csr_matrix((np.ones(rows.size), (rows, cols)), shape=(positions.shape[0], goals.shape[0]))
    matched = maximum_bipartite_matching(graph, perm_type="column")
    return float((matched >= 0).sum() / min(goals.shape[0], positions.shape[0]))


def colliding_pairs(positions: np.ndarray, robot_radius: float) -> set[tuple[int, int]]:
    """Pairs (i < j) of robots [N, 2] whose centres are closer than 2 r."""
    return set(cKDTree(positions).query_pairs(r=2 * robot_radius * (1 - 1e-9)))


def min_separation(positions: np.ndarray) -> float:
    """Smallest distance between two robot centres, m (inf for one robot)."""
    if positions.shape[0] < 2:
        return float("inf")
    distance, _ = cKDTree(positions).query(positions, k=2)
    return float(distance[:, 1].min())


def obstacle_hits(positions: np.ndarray, obstacles: np.ndarray, robot_radius: float) -> set[tuple[int, int]]:
    """(robot, obstacle) pairs overlapping: centre distance < r + obstacle radius."""
    if obstacles.shape[0] == 0:
        return set()
    gap = np.linalg.norm(positions[:, None] - obstacles[None, :, :2], axis=-1) - obstacles[None, :, 2] - robot_radius
    return {(int(i), int(m)) for i, m in zip(*np.nonzero(gap < -1e-9))}


def path_lengths(trajectory: np.ndarray) -> np.ndarray:
    """[N] path length of each robot over a [T, N, 2] trajectory, m."""
    return np.linalg.norm(np.diff(trajectory, axis=0), axis=-1).sum(axis=0)
