"""Robots without a goal (spares: more robots than goals): where they stand by.

A spare holds no goal of the plan (gpg_core.assignment.plan); its observation
shows its stand-by point first (gpg_core.observation): STANDBY_DISTANCE short of
its nearest goal, where it is when nearer, and never within SPARE_CLEARANCE of a
goal (there it would keep the goal's holder off it). Near the swarm's work a
spare stays within earshot of the robots on the goals, so that a goal left by a
robot that stops is planned for a spare: left where they started, the spares of
a formation formed a group of their own, out of range, and the goals of the
robots that stopped there went to no one.
"""
from __future__ import annotations

import numpy as np

NO_GOAL = -1  # a robot that holds no goal
HOLD = -2  # a robot that holds no goal yet and stays where it is (waiting for its first plan)
STANDBY_DISTANCE = 1.2  # m from its nearest goal within which a spare stands by
SPARE_CLEARANCE = 0.4  # m: the least distance from a goal at which a spare stands (two robot diameters). A spare
# that started 0.11 m from a goal and stood there kept its holder at 0.09-0.11 m, on and off the goal


def held_goals(assigned: np.ndarray, goal_count: int) -> np.ndarray:
    """Goal ids as held against a list of `goal_count` goals: ids past its end mean no goal (NO_GOAL)."""
    assigned = np.asarray(assigned, dtype=np.int64)
    return np.where((assigned >= 0) & (assigned < goal_count), assigned, np.where(assigned == HOLD, HOLD, NO_GOAL))


def standby_points(own_xy: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """[B, Q, 2] where spares at own_xy [B, Q, 2] (m) stand by, from their nearest goal of goals [B, G, 2]:
    STANDBY_DISTANCE short of it on the way to it, where they are when nearer, and, nearer than SPARE_CLEARANCE,
    that far from it along the line from the goal through the spare."""
    offset = goals[:, None] - own_xy[:, :, None]  # B x Q x G x 2
    distance = np.linalg.norm(offset, axis=-1)
    nearest = np.argmin(distance, axis=-1)[..., None]
    toward = np.take_along_axis(offset, nearest[..., None], 2)[:, :, 0]
    gap = np.take_along_axis(distance, nearest, 2)
    away = np.where(gap > 1e-9, -toward / np.maximum(gap, 1e-9), np.array([1.0, 0.0]))  # unit vector, goal -> spare
    short = own_xy + toward * np.maximum(0.0, 1.0 - STANDBY_DISTANCE / np.maximum(gap, 1e-9))
    return np.where(gap < SPARE_CLEARANCE, own_xy + away * (SPARE_CLEARANCE - gap), short)
