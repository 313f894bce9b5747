"""Robots without a goal (spares: more robots than goals): where they stand by.

A spare holds no goal of the plan (gpg_core.assignment.plan); its observation
shows its stand-by point first (gpg_core.observation). It stays where it is,
near the swarm's work, except that it never stands within SPARE_CLEARANCE of a
goal: there it would keep the goal's holder off it.
"""
from __future__ import annotations

import numpy as np

NO_GOAL = -1  # a robot that holds no goal
SPARE_CLEARANCE = 0.4  # m: the least distance from a goal at which a spare stands (two robot diameters). A spare
# that started 0.11 m from a goal and stood there kept its holder at 0.09-0.11 m, on and off the goal


def held_goals(assigned: np.ndarray, goal_count: int) -> np.ndarray:
    """Goal ids as held against a list of `goal_count` goals: ids past its end mean no goal (NO_GOAL)."""
    assigned = np.asarray(assigned, dtype=np.int64)
    return np.where((assigned >= 0) & (assigned < goal_count), assigned, NO_GOAL)


def standby_points(own_xy: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """[B, Q, 2] where spares at own_xy [B, Q, 2] (m) stand by: where they are, or, nearer than SPARE_CLEARANCE
    to their nearest goal of goals [B, G, 2], that far from it along the line from the goal through the spare."""
    offset = goals[:, None] - own_xy[:, :, None]  # B x Q x G x 2
    distance = np.linalg.norm(offset, axis=-1)
    nearest = np.argmin(distance, axis=-1)[..., None]
    toward = np.take_along_axis(offset, nearest[..., None], 2)[:, :, 0]
    gap = np.take_along_axis(distance, nearest, 2)
    away = np.where(gap > 1e-9, -toward / np.maximum(gap, 1e-9), np.array([1.0, 0.0]))  # unit vector, goal -> spare
    return np.where(gap < SPARE_CLEARANCE, own_xy + away * (SPARE_CLEARANCE - gap), own_xy)
