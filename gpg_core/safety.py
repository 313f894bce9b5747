"""Decentralised safety filter (shield): a discrete-time control barrier function.

Robot i changes its own velocity command only, using the robots and obstacles
it senses within `reach` = 2 r + 2 v_max dt (nothing farther can reach it in
one step; for the point mass, plus twice the stopping distance v_max^2 / 2 a_max). For every sensed robot j, with d = |p_i - p_j|, n = (p_i - p_j)/d,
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
is blocked to less than half its speed and the detour is faster without going
backwards. Robots pressed against a wall of others then
slide along it instead of stopping, all turning the same way.

For the point mass the desired acceleration a becomes the desired next
velocity v + dt a, which is shielded with the closing speed also bounded by
`braking_speed` so that both robots can still brake in time. Those half-planes
only steer: what makes the point mass exact is the last stage,
`gpg_core.braking.keep_braking_segments_apart`, which moves the velocity
towards full braking until every robot's braking segment stays 2 r from every
other's (it needs the sensed robots' velocities). The velocity is then turned
back into an acceleration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpg_core.braking import MAX_OBSTACLES, keep_braking_segments_apart
from gpg_core.dynamics import Dynamics, clip_norm
from gpg_core.neighbors import gather_rows, nearest_within

MARGIN = 1e-6  # m kept in hand against rounding
BRAKING_SHARE = 0.5  # of a_max the braking bound counts on: the rest is left for braking off-axis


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
        hold_s: s the command stays in force (real time: until the robot's next command lands; a loaded agent
            steps every second or third period), 0: one step dt. The bounds then let alpha of a gap close over
            max(dt, hold_s), not per step, and robots within that reach count.
    """

    robot_radius: float = 0.1
    alpha: float = 0.5
    max_neighbors: int = 24
    iterations: int = 8
    detour_angle: float = 0.7
    hold_s: float = 0.0

    def horizon(self, dynamics: Dynamics) -> float:
        """s over which a command acts: max(dt, hold_s)."""
        return max(dynamics.dt, self.hold_s)


def braking_speed(gap, a_max: float, dt: float, robots: int):
    """Largest closing speed c (m/s) of each of `robots` robots from which braking at a_max stops within `gap` (m).

    With the semi-implicit step a robot closing at c this step and braking after
    covers c dt + dt sum_k (c - k a dt) = c^2 / (2 a) + c dt / 2; `robots` of them
    must fit in the gap: c = a (sqrt(dt^2 + 8 h / (robots a)) - dt) / 2. The bound
    is invariant: after one step of full braking it holds again, exactly.
    """
    gap = np.maximum(gap, 0.0)
    return a_max * (np.sqrt(dt * dt + 8.0 * gap / (robots * a_max)) - dt) / 2


def _disk_constraints(spec: SafetySpec, dynamics: Dynamics, own, centres, clearances, sharing: int, point_mass: bool):
    """Half-planes n . v >= b keeping robots `own` [B, Q, 2] the sum of `clearances` (m, scalars or
    [B, Q, C]) away from `centres` [B, Q, C, 2].

    `sharing` robots share the responsibility (2 for a robot pair, 1 for an obstacle):
    b = -alpha h / (sharing T), T = max(dt, hold_s), tightened for the point mass to the braking speed.
    """
    offset = own[:, :, None] - centres  # B x Q x C x 2
    distance = np.linalg.norm(offset, axis=-1)
    gap = distance
    for clearance in clearances:  # subtracted one by one: the same rounding wherever it is used
        gap = gap - clearance
    gap = gap - MARGIN
    bound = -spec.alpha * gap / (sharing * spec.horizon(dynamics))
    if point_mass:  # every robot involved must still be able to brake in time
        bound = np.maximum(bound, -braking_speed(gap, BRAKING_SHARE * dynamics.a_max, dynamics.dt, robots=sharing))
    return offset / np.maximum(distance, 1e-12)[..., None], bound


def _constraints(spec: SafetySpec, dynamics: Dynamics, positions, rows, obstacles, velocities):
    """Half-planes a . v >= b for robots `rows`: a [B, Q, C, 2], b [B, Q, C], valid [B, Q, C]."""
    r = spec.robot_radius
    point_mass = velocities is not None
    own = positions[:, rows]
    travel = dynamics.v_max * spec.horizon(dynamics)  # farthest a robot moves under one command ...
    if point_mass:  # ... or, for the point mass, before it can stop
        travel += dynamics.v_max ** 2 / (2 * BRAKING_SHARE * dynamics.a_max)
    near = nearest_within(own, positions, spec.max_neighbors, 2 * r + 2 * travel + MARGIN, exclude=rows)
    normal, bound = _disk_constraints(spec, dynamics, own, gather_rows(positions, near.index), (2 * r,), 2, point_mass)
    normals, bounds, valid = [normal], [bound], [near.valid]
    if obstacles is not None and obstacles.shape[1]:
        reach = r + travel + float(obstacles[..., 2].max()) + MARGIN
        near_obstacles = nearest_within(own, obstacles[..., :2], min(obstacles.shape[1], MAX_OBSTACLES), reach)
        disk = gather_rows(obstacles, near_obstacles.index)
        normal, bound = _disk_constraints(spec, dynamics, own, disk[..., :2], (r, disk[..., 2]), 1, point_mass)
        normals.append(normal)
        bounds.append(bound)
        valid.append(near_obstacles.valid)
    return np.concatenate(normals, 2), np.concatenate(bounds, 2), np.concatenate(valid, 2)


def project_velocity(desired, normals, bounds, valid, v_max: float, iterations: int, reach=None):
    """Nearest v to `desired` [B, Q, 2] with normals . v >= bounds, |v| <= v_max and, if given,
    |v - centre| <= radius for reach = (centre [B, Q, 2], radius), the velocities one step of
    bounded acceleration can reach.

    The result is then moved back along the segment to an anchor until every
    half-plane holds: the anchor is v = 0 (single integrator; feasible while no
    pair overlaps) or, with `reach`, the full-braking velocity (the point of the
    reachable disk nearest 0), which `braking_speed` keeps feasible up to the
    turn of the pair normals, projected onto the constraints to absorb that
    turn. So the output always respects the limits and, whenever the anchor
    does, every constraint.
    """
    bounds = np.where(valid, np.minimum(bounds, 0.0), -np.inf)  # v = 0 stays feasible
    disks = [(np.zeros_like(desired), v_max)] + ([reach] if reach is not None else [])
    anchor = np.zeros_like(desired)
    if reach is not None:
        # Full braking keeps the direction of travel; when the normal of a pair
        # has turned under a fast tangential motion it can fall short by a hair,
        # so the anchor is projected onto the half-planes within the reachable disk.
        anchor = _dykstra(reach[0] - clip_norm(reach[0], reach[1]), normals, bounds, disks, iterations)
    v = _dykstra(desired, normals, bounds, disks, iterations)
    # Largest s in [0, 1] with every half-plane holding at anchor + s (v - anchor).
    along_anchor = np.einsum("bqcd,bqd->bqc", normals, anchor)
    along_step = np.einsum("bqcd,bqd->bqc", normals, v - anchor)
    violated = along_anchor + along_step < bounds
    limit = np.where(violated & (along_step < 0), (bounds - along_anchor) / np.where(along_step < 0, along_step, -1.0), 1.0)
    scale = np.clip(limit.min(axis=-1, initial=1.0), 0.0, 1.0)
    return anchor + (v - anchor) * scale[..., None]


def _dykstra(v, normals, bounds, disks, iterations: int):
    """Dykstra's alternating projections of v [B, Q, 2] onto the half-planes
    normals . v >= bounds and the disks |v - centre| <= radius; the disks hold exactly on return.

    One robot (B = Q = 1, what each robot_agent computes) goes through `_dykstra_one_robot`: the
    same operations on Python floats, bit for bit, about 15 x faster than numpy on 2-vectors."""
    if v.shape[:2] == (1, 1):
        return _dykstra_one_robot(v, normals, bounds, disks, iterations)
    count = normals.shape[2]
    corrections = np.zeros(normals.shape[:3] + (2,))
    disk_corrections = [np.zeros_like(v) for _ in disks]
    for _ in range(iterations):
        for c in range(count):
            y = v + corrections[:, :, c]
            slack = np.einsum("bqd,bqd->bq", normals[:, :, c], y) - bounds[:, :, c]
            v_new = y - np.minimum(slack, 0.0)[..., None] * normals[:, :, c]
            corrections[:, :, c] = y - v_new
            v = v_new
        for d, (centre, radius) in enumerate(disks):
            y = v + disk_corrections[d]
            v_new = centre + clip_norm(y - centre, radius)
            disk_corrections[d] = y - v_new
            v = v_new
    for centre, radius in disks:
        v = centre + clip_norm(v - centre, radius)
    return v


def _dykstra_one_robot(v, normals, bounds, disks, iterations: int):
    """`_dykstra` for one robot, in Python floats and in `_dykstra`'s order of operations (so bit for bit
    its result): a half-plane step y = v + p_c, v = y - min(n_c . y - b_c, 0) n_c, p_c = y - v; a disk step
    v = centre + clip_norm(y - centre, radius); `iterations` passes, then every disk once more."""
    planes = [(nx, ny, bound, [0.0, 0.0]) for (nx, ny), bound in zip(normals[0, 0].tolist(), bounds[0, 0].tolist())]
    circles = [(*centre[0, 0].tolist(), float(radius), [0.0, 0.0]) for centre, radius in disks]  # centres [1, 1, 2]
    vx, vy = v[0, 0].tolist()
    for _ in range(iterations):
        for nx, ny, bound, correction in planes:
            yx, yy = vx + correction[0], vy + correction[1]
            slack = nx * yx + ny * yy - bound
            step = slack if slack < 0.0 else 0.0
            vx, vy = yx - step * nx, yy - step * ny
            correction[0], correction[1] = yx - vx, yy - vy
        for cx, cy, radius, correction in circles:
            yx, yy = vx + correction[0], vy + correction[1]
            vx, vy = _clip_to_disk(yx, yy, cx, cy, radius)
            correction[0], correction[1] = yx - vx, yy - vy
    for cx, cy, radius, _ in circles:
        vx, vy = _clip_to_disk(vx, vy, cx, cy, radius)
    return np.array([[[vx, vy]]])


def _clip_to_disk(x: float, y: float, cx: float, cy: float, radius: float) -> tuple[float, float]:
    """centre + clip_norm(point - centre, radius) on floats (clip_norm's operations: sqrt, max, divide)."""
    dx, dy = x - cx, y - cy
    scale = radius / max(math.sqrt(dx * dx + dy * dy), radius)
    return cx + dx * scale, cy + dy * scale


def shield(
    spec: SafetySpec,
    dynamics: Dynamics,
    positions: np.ndarray,
    command: np.ndarray,
    obstacles: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    rows: np.ndarray | None = None,
    may_detour: np.ndarray | None = None,
) -> np.ndarray:
    """Safe commands of robots `rows` (default all); `may_detour` [B, Q] bool: the robots that may take the
    deadlock-breaking detour (default all; a robot on its final approach does not, gpg_core.docking).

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
    normals, bounds, valid = _constraints(spec, dynamics, positions, rows, obstacles, own_velocity)
    # Constraints no robot has (padding) are no-ops in the projections: drop them (a robot
    # alone mostly has 0-3 neighbours within reach out of max_neighbors slots).
    used = valid.any(axis=(0, 1))
    normals, bounds, valid = normals[:, :, used], bounds[:, :, used], valid[:, :, used]
    desired = command if not point_mass else own_velocity + dynamics.dt * clip_norm(command, dynamics.a_max)
    reach = (own_velocity, dynamics.a_max * dynamics.dt) if point_mass else None
    safe = project_velocity(desired, normals, bounds, valid, dynamics.v_max, spec.iterations, reach)
    if spec.detour_angle:
        safe = _break_deadlocks(spec, dynamics, desired, safe, normals, bounds, valid, reach, may_detour)
    if not point_mass:
        return safe
    # The half-planes above steer; the braking segments make it exact (see gpg_core.braking).
    safe = keep_braking_segments_apart(dynamics, spec.robot_radius, positions, velocities, safe, rows, obstacles)
    return (safe - own_velocity) / dynamics.dt


def _break_deadlocks(spec: SafetySpec, dynamics: Dynamics, desired, safe, normals, bounds, valid, reach,
                     may_detour=None):
    """Take the clockwise detour where it beats a blocked straight command (see module docstring), for
    the robots that `may_detour` [B, Q] (None: all)."""
    speed = np.linalg.norm(desired, axis=-1)
    blocked = np.linalg.norm(safe, axis=-1) < 0.5 * np.minimum(speed, dynamics.v_max)
    if may_detour is not None:
        blocked &= may_detour
    if not blocked.any():
        return safe
    cos, sin = np.cos(spec.detour_angle), np.sin(spec.detour_angle)
    turned = np.stack([cos * desired[..., 0] + sin * desired[..., 1], -sin * desired[..., 0] + cos * desired[..., 1]], -1)
    detour = project_velocity(turned, normals, bounds, valid, dynamics.v_max, spec.iterations, reach)
    # Faster and not backwards: a sideways step counts, it is what breaks a symmetric deadlock.
    faster = np.linalg.norm(detour, axis=-1) > np.linalg.norm(safe, axis=-1) + 1e-9
    better = blocked & faster & (np.einsum("bqd,bqd->bq", detour, desired) >= 0.0)
    return np.where(better[..., None], detour, safe)
