"""Groups of robots out of each other's earshot at the start, and what the best decentralised plan does there.

Robots hear each other over the protocol's links (gpg_core.assignment.links: each
robot's `links` nearest within the communication radius, symmetric), relayed.
Robots in separate components of that graph at the start cannot learn of each
other until they come within range while driving: each group plans the goals
best for itself (CAPT of its robots over the whole goal list), and two groups may
pick one goal.

`decentralised_bound` is the time such a swarm needs at best: every group drives
its own CAPT plan in straight lines at v_max; whenever robots of two groups come
within the communication radius the groups merge and drive the CAPT plan of their
robots from where they stand; it ends when every goal is covered (or, with more
goals than robots, every robot holds one). With one group it is CAPT's makespan.
The acceptance of scenes that start in several groups is measured against it.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gpg_core.assignment.links import links_of
from gpg_core.capt import capt_assignment
from gpg_core.metrics import coverage


def group_labels(positions: np.ndarray, links: int, comm_radius: float) -> np.ndarray:
    """[N] the group of each robot at positions [N, 2] (m): the components of the link graph."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    count = len(positions)
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    near = links_of(positions[None], np.arange(count)[None], links, comm_radius)[0]
    rows, slots = np.nonzero(near >= 0)
    adjacency = coo_matrix((np.ones(len(rows)), (rows, near[rows, slots])), shape=(count, count))
    return connected_components(adjacency, directed=True, connection="weak")[1]


def start_groups(config, starts: np.ndarray) -> list[int]:
    """The sizes of the groups (largest first) of robots at `starts` [N, 2] (m) under ControllerConfig `config`'s
    assignment links."""
    labels = group_labels(starts, config.assignment.links, config.comm_radius)
    return sorted(np.bincount(labels).tolist(), reverse=True) if len(labels) else []


def separated_groups_note(config, starts: np.ndarray) -> str | None:
    """One line for the user when a policy with the assignment (ControllerConfig `config`) starts robots at
    `starts` [N, 2] (m) in more than one group out of communication range of each other, else None."""
    if config.observation.goal_selection != "assigned":
        return None
    sizes = start_groups(config, starts)
    if len(sizes) < 2:
        return None
    shown = ", ".join(str(size) for size in sizes[:8]) + (", ..." if len(sizes) > 8 else "")
    return (f"the robots start in {len(sizes)} groups out of communication range of each other ({shown} robots): "
            f"each plans its own goals until its robots meet another group's; compare with the decentralised "
            f"bound (gpg_core.assignment.groups.decentralised_bound)")


def decentralised_bound(starts: np.ndarray, goals: np.ndarray, links: int, comm_radius: float, v_max: float,
                        goal_radius: float, dt: float = 0.1, max_time: float = 600.0) -> float:
    """s: the time the best decentralised plan takes to cover goals [M, 2] from starts [N, 2] (m), robots at
    v_max (m/s) that hear each other over `links` within `comm_radius` (see module docstring), in steps of dt
    (s). inf if not done by max_time."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    positions = starts.copy()
    group = group_labels(starts, links, comm_radius)
    target = _group_plans(positions, goals, group)
    for step in range(int(math.ceil(max_time / dt)) + 1):
        if coverage(positions, goals, goal_radius) >= 1.0:
            return step * dt
        offset = np.where(target[:, None] >= 0, goals[np.maximum(target, 0)] - positions, 0.0)
        distance = np.linalg.norm(offset, axis=-1, keepdims=True)
        positions = positions + offset * np.minimum(1.0, v_max * dt / np.maximum(distance, 1e-12))
        heard = group_labels(positions, links, comm_radius)
        merged = _merge(group, heard)
        old_groups = np.array([len(np.unique(group[merged == label])) for label in merged])
        if (old_groups > 1).any():
            changed = old_groups > 1
            group = merged
            replanned = _group_plans(positions, goals, group)
            target = np.where(changed, replanned, target)
    return math.inf


def _group_plans(positions: np.ndarray, goals: np.ndarray, group: np.ndarray) -> np.ndarray:
    """[N] each robot's goal in its group's own CAPT plan from `positions` (-1: none)."""
    target = np.full(len(positions), -1, dtype=np.int64)
    for label in np.unique(group):
        members = np.flatnonzero(group == label)
        target[members] = capt_assignment(positions[members], goals)
    return target


def _merge(group: np.ndarray, heard: np.ndarray) -> np.ndarray:
    """Groups joined wherever robots of two of them are in one component of `heard`: labels [N]."""
    count = len(group)
    rows = np.concatenate([np.arange(count), np.arange(count)])
    cols = np.concatenate([count + group, count + np.max(group) + 1 + heard])
    size = count + np.max(group) + np.max(heard) + 2
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(size, size))
    return connected_components(graph, directed=False)[1][:count]


def against_decentralised_bound(config, scenario, time_to_cover: float | None) -> tuple[int, float | None]:
    """(start groups, time_to_cover (s) / decentralised_bound) of `scenario` under ControllerConfig `config`; the
    ratio None for a scene that starts in one group (CAPT's makespan is its bound) or was never covered."""
    groups = len(start_groups(config, scenario.starts))
    if groups < 2 or time_to_cover is None:
        return groups, None
    best = decentralised_bound(scenario.starts, scenario.goals, config.assignment.links, config.comm_radius,
                               config.dynamics.v_max, scenario.goal_radius)
    return groups, time_to_cover / best
