"""Run metrics in numpy, sparse so they hold at N = 1000.

coverage: the share of goals matched to distinct robots within the goal radius
(a maximum bipartite matching on the robot-goal pairs closer than the radius),
so that one robot sitting between two goals covers only one of them; out of
min(robots, goals), so spare robots or free goals do not count against a run.

Liveness (`StallWatch`): a robot *stalls* at step t when over the last
STALL_WINDOW_S it stayed within STILL_M of where it stands at t (a robot that
drives off and turns back to the same spot did not stand still), it stands
farther than the goal radius from every goal, and more goals are uncovered than
robots are moving (so at least one uncovered goal has no robot on its way to
it: a spare standing by while a holder drives to the last goal does not count).
Robots stopped by a fault (`gpg-eval --kill`) are left out: they cannot move. A
run that ends covered may still have stalled on the way; a run that stalls and
never recovers is what this catches early (robots frozen against robots on
their goals, a goal planned for no one).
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


BLOCK_SAMPLES = (0.0, 0.25, 0.5, 0.75, 0.95)  # radii, in goal radii, of the points tried within a goal's disk
BLOCK_ANGLES = 64  # points tried per radius


def blocked_goals(goals: np.ndarray, stopped: np.ndarray, robot_radius: float, goal_radius: float) -> np.ndarray:
    """Indices of the goals [M, 2] (m) that no robot covers or can: no robot stopped at `stopped` [S, 2] (m) stands
    within goal_radius, and every point tried within 0.95 goal_radius of the goal (BLOCK_SAMPLES x BLOCK_ANGLES)
    is closer than 2 robot_radius to one of them, so a robot standing there would overlap it. A robot stopped
    0.1 m from a goal of radius 0.1 m, robots 0.1 m in radius, blocks it: the only clear point left is on the
    disk's edge, which does not count."""
    goals = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    stopped = np.asarray(stopped, dtype=np.float64).reshape(-1, 2)
    if len(goals) == 0 or len(stopped) == 0:
        return np.zeros(0, dtype=np.int64)
    angle = np.linspace(0.0, 2 * np.pi, BLOCK_ANGLES, endpoint=False)
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    offsets = np.concatenate([fraction * goal_radius * ring for fraction in BLOCK_SAMPLES])  # [P, 2]
    tree = cKDTree(stopped)
    nearest = tree.query(goals)[0]
    near = np.flatnonzero((nearest >= goal_radius) & (nearest < goal_radius + 2 * robot_radius))
    blocked = [m for m in near
               if (tree.query(goals[m] + offsets)[0] < 2 * robot_radius * (1 - 1e-9)).all()]
    return np.asarray(blocked, dtype=np.int64)


def goals_held_twice(held: dict[int, int]) -> dict[int, list[int]]:
    """Goals that more than one robot holds: goal -> its holders in id order, from `held` {robot id: goal it
    holds, -1: none}. At the end of a run each is a goal the robots' tables never agreed on; another goal
    then has no holder (robots apart since the start, or a group that spread out of reach)."""
    holders: dict[int, list[int]] = {}
    for robot, goal in sorted(held.items()):
        if goal >= 0:
            holders.setdefault(int(goal), []).append(int(robot))
    return {goal: robots for goal, robots in sorted(holders.items()) if len(robots) > 1}


STALL_WINDOW_S = 2.0  # s a robot must stand still to stall
STILL_M = 0.05  # m it may move in that window and still stand still


class StallWatch:
    """The robots that stalled (module docstring) over a trajectory fed step by step; dt in s."""

    def __init__(self, dt: float):
        self.window = max(1, int(round(STALL_WINDOW_S / dt)))
        self.dt = dt
        self.robots: set[int] = set()  # robots that stalled at some step
        self.robot_steps = 0  # robot-steps stalled

    def record(self, trajectory: list, goals: np.ndarray, goal_radius: float, covered: float,
               since: int = 0, stopped=()) -> None:
        """The step just appended to `trajectory` (positions [N, 2] per step, m), `covered` its coverage of
        goals [M, 2] (m), which came into force at step `since` (a robot counts only what it did since);
        `stopped`: robots a fault stopped (never counted as stalled)."""
        if covered >= 1.0 or len(trajectory) - 1 - since < self.window or len(goals) == 0:
            return
        now = trajectory[-1]
        window = np.asarray(trajectory[-1 - self.window:])  # [window + 1, N, 2]
        still = (np.linalg.norm(window - now, axis=-1) < STILL_M).all(axis=0)
        uncovered = int(round((1.0 - covered) * min(len(goals), len(now))))
        moving = int((~still).sum())
        if uncovered <= moving:
            return
        away = cKDTree(goals).query(now[still])[0] > goal_radius
        stalled = np.setdiff1d(np.flatnonzero(still)[away], np.asarray(list(stopped), dtype=np.int64))
        self.robots.update(int(n) for n in stalled)
        self.robot_steps += len(stalled)

    def metrics(self) -> dict:
        return {"stalled_robots": len(self.robots), "stalled_robot_s": round(self.robot_steps * self.dt, 3)}
