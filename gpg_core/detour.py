"""Goal directions that go around the obstacles a robot senses (beyond the paper).

A policy that heads for the relative goal vector stops for good in a pocket
between two disks that nearly touch: both push back, the goal pulls in, and
no sideways turn of the command is free. Here, before the goal vectors enter
the observation, robot n (at p) bends each one around what it senses:

1. every sensed disk (c, rho) is inflated to R = rho + `clearance` (the robot
   radius plus a margin) and seen from p as the bearing interval
   beta +- asin(R / |c - p|) (a half-turn either side when p is inside);
2. disks closer than 2 `clearance` to each other (no robot passes between)
   form clusters (connected components);
3. a goal at distance d_g is blocked when its bearing lies in the interval of
   a disk that starts before the goal, |c - p| - R < d_g; the union of the
   intervals of that disk's cluster is then one interval [theta_g + L, theta_g + H];
4. the goal vector is replaced by a waypoint beyond the nearer edge of that
   interval, turned by L - min(EDGE_ANGLE, -L) or H + min(EDGE_ANGLE, H) (the
   bend grows from zero as a goal's bearing enters the interval, so a rounding
   difference never makes a different run), at the tangent
   distance sqrt(|c - p|^2 - R^2) of the cluster's disks; a cluster that
   surrounds the robot leaves the goal as it is.

It uses only the disks within the sensing radius and the goal list, so it is
decentralised, and numpy only (the robot agent runs it).
"""
from __future__ import annotations

import numpy as np

EDGE_ANGLE = 0.15  # rad beyond the cluster's edge, so the waypoint clears it


def _wrap(angle):
    """Angles (rad) wrapped into [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _clusters(centres, radii, present):
    """[..., K, K] bool: disks i, j in one cluster (chains of disks whose gap is below 0)."""
    gap = np.linalg.norm(centres[..., :, None, :] - centres[..., None, :, :], axis=-1) - radii[..., :, None] - radii[..., None, :]
    linked = (gap < 0) & present[..., :, None] & present[..., None, :]
    reach = linked | np.eye(linked.shape[-1], dtype=bool)
    for _ in range(int(np.ceil(np.log2(max(linked.shape[-1], 2))))):  # transitive closure by squaring
        reach = (reach[..., :, :, None] & reach[..., None, :, :]).any(-2)
    return reach


def bend_around_obstacles(relative_goals, disks, present, clearance: float):
    """Goal vectors [B, Q, G, 2] (m, relative to each robot) bent around sensed disks.

    Args:
        relative_goals: [B, Q, G, 2] goal positions relative to the robots, m.
        disks: [B, Q, K, 3] sensed disks (x, y, rho) relative to the robots, m.
        present: [B, Q, K] bool, disks actually sensed.
        clearance: inflation of every disk, m (robot radius + margin).
    Returns:
        [B, Q, G, 2] waypoints (m, relative), equal to the goals where nothing blocks them.
    """
    if disks.shape[-2] == 0 or not present.any():
        return relative_goals
    centres, radii = disks[..., :2], disks[..., 2] + clearance
    distance = np.linalg.norm(centres, axis=-1)  # B x Q x K
    bearing = np.arctan2(centres[..., 1], centres[..., 0])
    half = np.where(distance > radii, np.arcsin(np.clip(radii / np.maximum(distance, 1e-12), 0, 1)), np.pi / 2)
    tangent = np.sqrt(np.maximum(distance ** 2 - radii ** 2, 0.0))
    cluster = _clusters(centres, radii, present)  # B x Q x K x K

    goal_distance = np.linalg.norm(relative_goals, axis=-1)  # B x Q x G
    goal_bearing = np.arctan2(relative_goals[..., 1], relative_goals[..., 0])
    offset = _wrap(bearing[..., None, :] - goal_bearing[..., :, None])  # B x Q x G x K: disk bearing - goal's
    starts_before = (distance - radii)[..., None, :] < goal_distance[..., None]
    blocks = (np.abs(offset) < half[..., None, :]) & starts_before & present[..., None, :]
    blocked = blocks.any(-1)
    if not blocked.any():
        return relative_goals
    # The nearest blocking disk's cluster, as a mask over disks: B x Q x G x K.
    first = np.argmin(np.where(blocks, distance[..., None, :], np.inf), axis=-1)
    members = np.take_along_axis(cluster, first[..., None], axis=-2) & present[..., None, :]
    low = np.where(members, offset - half[..., None, :], np.inf).min(-1)
    high = np.where(members, offset + half[..., None, :], -np.inf).max(-1)
    bend = blocked & ~(high - low >= 2 * np.pi - 2 * EDGE_ANGLE)  # a cluster all around: nothing to gain
    # Beyond the nearer edge by EDGE_ANGLE, or by as much as the goal lies inside the interval
    # when that is less: the bend then grows from zero as the goal's bearing enters it.
    turn = np.where(-low <= high, low - np.minimum(EDGE_ANGLE, -low), high + np.minimum(EDGE_ANGLE, high))
    turn = np.where(bend, turn, 0.0)
    reach = np.where(members, tangent[..., None, :], np.inf).min(-1)
    length = np.minimum(goal_distance, np.maximum(reach, clearance))
    heading = goal_bearing + turn
    waypoint = np.stack([np.cos(heading), np.sin(heading)], -1) * length[..., None]
    return np.where(bend[..., None], waypoint, relative_goals)
