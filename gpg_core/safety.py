"""Decentralised safety filter (shield): a discrete-time control barrier function.

Robot i changes its own velocity command only, using the robots and obstacles
it senses within `reach` = 2 r + 2 v_max dt (nothing farther can reach it in
one step). For every sensed robot j, with d = |p_i - p_j|, n = (p_i - p_j)/d,
h = d - 2r, it keeps

    n . v_i >= -alpha * h / (2 dt)                                  (pair)

and for every obstacle disk (c, rho), d = |p_i - c|, h = d - r - rho,

    n . v_i >= -alpha * h / dt                                      (obstacle)

If both robots of a pair obey (pair), their next distance is at least
n . (p_ij + dt v_ij) >= d - alpha h >= 2r for alpha <= 1, exactly, because a
vector is never shorter than its projection on a unit vector. Responsibility
is split in halves (reciprocal), so no robot needs to know the other's command.

The command closest to the desired one under these half-planes and |v| <= v_max
is approximated by Dykstra's alternating projections, then scaled towards 0
(v = 0 satisfies every constraint while h >= 0) until every constraint holds:
the output is always feasible, whatever the number of iterations.

Deadlock breaking (right-hand rule): the desired velocity turned clockwise by
`detour_angle` is shielded too, and a robot takes it when the straight command
is blocked to less than half its speed and the detour makes more progress
along the desired direction. Robots pressed against a wall of others then
slide along it instead of stopping, all turning the same way.

For the point mass the desired acceleration a becomes the desired next
velocity v + dt a, which is shielded with the closing speed also bounded by
sqrt(a_max h) so that both robots can still brake in time; the shielded
velocity is turned back into an acceleration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpg_core.dynamics import Dynamics, clip_norm
from gpg_core.neighbors import gather_rows, nearest_within

MARGIN = 1e-6  # m kept in hand against rounding


@dataclass(frozen=True)
class SafetySpec:
    """Safety filter settings.

    Attributes:
        robot_radius: m.
        alpha: CBF rate in (0, 1]: share of the remaining gap that may close per step.
        max_neighbors: robots considered per robot (all robots within reach
            fit: disks of radius r packed within 2r + 2 v_max dt).
        iterations: Dykstra passes.
        detour_angle: clockwise turn of the deadlock-breaking detour, rad (0: off).
    """

    robot_radius: float = 0.1
    alpha: float = 0.5
    max_neighbors: int = 24
    iterations: int = 8
    detour_angle: float = 0.7


def _constraints(spec: SafetySpec, dynamics: Dynamics, positions, rows, obstacles, velocities):
    """Half-planes a . v >= b for robots `rows`: a [B, Q, C, 2], b [B, Q, C], valid [B, Q, C]."""
    dt, r = dynamics.dt, spec.robot_radius
    own = positions[:, rows]
    reach = 2 * r + 2 * dynamics.v_max * dt + MARGIN
    near = nearest_within(own, positions, spec.max_neighbors, reach, exclude=rows)
    offset = own[:, :, None] - gather_rows(positions, near.index)  # B x Q x C x 2
    distance = np.linalg.norm(offset, axis=-1)
    normal = offset / np.maximum(distance, 1e-12)[..., None]
    gap = distance - 2 * r - MARGIN
    bound = -spec.alpha * gap / (2 * dt)
    if velocities is not None:  # point mass: both robots must still be able to brake
        bound = np.maximum(bound, -np.sqrt(np.maximum(dynamics.a_max * gap, 0.0)))
    normals, bounds, valid = [normal], [bound], [near.valid]
    if obstacles is not None and obstacles.shape[1]:
        obstacle_reach = r + dynamics.v_max * dt + float(obstacles[..., 2].max()) + MARGIN
        k = min(obstacles.shape[1], 8)
        near_obstacles = nearest_within(own, obstacles[..., :2], k, obstacle_reach)
        disk = gather_rows(obstacles, near_obstacles.index)
        offset = own[:, :, None] - disk[..., :2]
        distance = np.linalg.norm(offset, axis=-1)
        obstacle_gap = distance - r - disk[..., 2] - MARGIN
        obstacle_bound = -spec.alpha * obstacle_gap / dt
        if velocities is not None:
            obstacle_bound = np.maximum(obstacle_bound, -np.sqrt(np.maximum(2 * dynamics.a_max * obstacle_gap, 0.0)))
        normals.append(offset / np.maximum(distance, 1e-12)[..., None])
        bounds.append(obstacle_bound)
        valid.append(near_obstacles.valid)
    return np.concatenate(normals, 2), np.concatenate(bounds, 2), np.concatenate(valid, 2)


def project_velocity(desired, normals, bounds, valid, v_max: float, iterations: int):
    """Nearest v to `desired` [B, Q, 2] with normals . v >= bounds and |v| <= v_max (feasible always)."""
    bounds = np.where(valid, np.minimum(bounds, 0.0), -np.inf)  # v = 0 stays feasible
    count = normals.shape[2]
    v = clip_norm(desired.copy(), v_max)
    corrections = np.zeros(normals.shape[:3] + (2,))
    disk_correction = np.zeros_like(v)
    for _ in range(iterations):
        for c in range(count):
            y = v + corrections[:, :, c]
            slack = np.einsum("bqd,bqd->bq", normals[:, :, c], y) - bounds[:, :, c]
            v_new = y - np.minimum(slack, 0.0)[..., None] * normals[:, :, c]
            corrections[:, :, c] = y - v_new
            v = v_new
        y = v + disk_correction
        v_new = clip_norm(y, v_max)
        disk_correction = y - v_new
        v = v_new
    along = np.einsum("bqcd,bqd->bqc", normals, v)
    violated = along < bounds
    ratio = np.where(violated, bounds / np.where(violated, along, -1.0), 1.0)  # in [0, 1) where violated
    scale = np.clip(ratio.min(axis=-1, initial=1.0), 0.0, 1.0)
    return v * scale[..., None]


def shield(
    spec: SafetySpec,
    dynamics: Dynamics,
    positions: np.ndarray,
    command: np.ndarray,
    obstacles: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """Safe commands of robots `rows` (default all).

    Args:
        positions: [B, N, 2] all robot positions, m (each robot uses those it senses).
        command: [B, Q, 2] desired velocities (single integrator, m/s) or
            accelerations (point mass, m/s^2) of robots `rows`.
        obstacles: [B, M, 3] disks, m.
        velocities: [B, N, 2] current velocities, m/s (point mass only).
    Returns:
        [B, Q, 2] commands of the same kind.
    """
    rows = np.arange(positions.shape[1]) if rows is None else np.asarray(rows, dtype=np.int64)
    point_mass = dynamics.kind == "double_integrator"
    own_velocity = velocities[:, rows] if point_mass else None
    normals, bounds, valid = _constraints(spec, dynamics, positions, rows, obstacles, own_velocity if point_mass else None)
    desired = command if not point_mass else own_velocity + dynamics.dt * clip_norm(command, dynamics.a_max)
    safe = project_velocity(desired, normals, bounds, valid, dynamics.v_max, spec.iterations)
    if spec.detour_angle:
        safe = _break_deadlocks(spec, dynamics, desired, safe, normals, bounds, valid)
    return safe if not point_mass else (safe - own_velocity) / dynamics.dt


def _break_deadlocks(spec: SafetySpec, dynamics: Dynamics, desired, safe, normals, bounds, valid):
    """Take the clockwise detour where it beats a blocked straight command (see module docstring)."""
    speed = np.linalg.norm(desired, axis=-1)
    blocked = np.linalg.norm(safe, axis=-1) < 0.5 * np.minimum(speed, dynamics.v_max)
    if not blocked.any():
        return safe
    cos, sin = np.cos(spec.detour_angle), np.sin(spec.detour_angle)
    turned = np.stack([cos * desired[..., 0] + sin * desired[..., 1], -sin * desired[..., 0] + cos * desired[..., 1]], -1)
    detour = project_velocity(turned, normals, bounds, valid, dynamics.v_max, spec.iterations)
    progress = lambda v: np.einsum("bqd,bqd->bq", v, desired)  # noqa: E731
    better = blocked & (progress(detour) > progress(safe))
    return np.where(better[..., None], detour, safe)
