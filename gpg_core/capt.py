"""CAPT, the centralised oracle (Turpin et al. 2014): assignment + synchronised straight lines.

Assignment: phi = argmin over permutations of sum_i |x_i - g_phi(i)|^2
(the Hungarian algorithm, scipy's linear_sum_assignment).
Trajectories: every robot moves on the straight line to its goal and all
arrive together at the makespan

    T = max_i |x_i - g_phi(i)| / v_max,    x_i(t) = x_i + (g_phi(i) - x_i) min(t / T, 1).

Precondition of its collision-freedom guarantee: starts pairwise and goals
pairwise more than 2 sqrt(2) R apart. `capt_plan` checks it and says which pair
breaks it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from gpg_core.scenario import closest_pair


@dataclass
class CaptPlan:
    """Attributes:
        assignment: [N] goal index of each robot (-1: none, a robot beyond the min(N, M) pairs).
        makespan: T, s.
        precondition_holds: whether the collision-freedom guarantee applies.
        precondition_message: which pair breaks the precondition ('' when it holds).
    """

    starts: np.ndarray
    goals: np.ndarray
    assignment: np.ndarray
    makespan: float
    precondition_holds: bool
    precondition_message: str

    def positions(self, t: float) -> np.ndarray:
        """[N, 2] robot positions at time t (s)."""
        share = 1.0 if self.makespan <= 0 else min(max(t / self.makespan, 0.0), 1.0)
        targets = np.where(self.assignment[:, None] >= 0, self.goals[np.maximum(self.assignment, 0)], self.starts)
        return self.starts + (targets - self.starts) * share


def capt_assignment(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """[N] goal index per robot minimising the sum of squared distances over min(N, M) robot-goal pairs
    (the rectangular assignment; -1 for the robots left without one when N > M)."""
    cost = ((starts[:, None, :] - goals[None, :, :]) ** 2).sum(-1)
    rows, cols = linear_sum_assignment(cost)
    assignment = np.full(starts.shape[0], -1, dtype=np.int64)
    assignment[rows] = cols
    return assignment


def capt_precondition(starts: np.ndarray, goals: np.ndarray, robot_radius: float) -> tuple[bool, str]:
    """(holds, message): starts and goals pairwise more than 2 sqrt(2) R apart."""
    needed = 2 * math.sqrt(2) * robot_radius
    for label, points in (("starts", starts), ("goals", goals)):
        closest = closest_pair(points)
        if closest is not None and closest[2] <= needed:
            i, j, d = closest
            return False, f"{label} {i} and {j} are {d:.3f} m apart, CAPT needs more than {needed:.3f} m"
    return True, ""


def capt_plan(starts: np.ndarray, goals: np.ndarray, v_max: float, robot_radius: float) -> CaptPlan:
    """Assignment, makespan (s) over the assigned pairs and precondition check for robots moving at most
    v_max (m/s); starts [N, 2] and goals [M, 2] in any numbers."""
    assignment = capt_assignment(starts, goals)
    paired = assignment >= 0
    makespan = (float(np.linalg.norm(goals[assignment[paired]] - starts[paired], axis=-1).max() / v_max)
                if paired.any() else 0.0)
    holds, message = capt_precondition(starts, goals, robot_radius)
    return CaptPlan(starts, goals, assignment, makespan, holds, message)
