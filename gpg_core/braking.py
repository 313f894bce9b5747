"""Exact safety of the point mass: braking segments that never come closer than 2 r.

A point mass at p with velocity v (speed u, direction e) that brakes at a_max
under the semi-implicit step of `gpg_core.dynamics` has speeds
u_k = max(u - k a_max dt, 0) and stops after

    s(u) = dt sum_{k>=1} u_k = dt (n u - a_max dt n (n + 1) / 2),  n = floor(u / (a_max dt))  (m),

never leaving its *braking segment* S = [p, p + s(u) e]. Braking one step
moves it to p' = p + dt u_1 e and its new segment is the rest of S.

Invariant kept for every pair of robots: dist(S_i, S_j) >= 2 r. Given it,
robot i and robot j compute the same separating line of S_i and S_j: through
the midpoint of their closest points c_i, c_j, normal n = (c_i - c_j) / |c_i - c_j|.
Robot i keeps its *next* segment S_i' on its side, n . x >= n . (c_i + c_j) / 2 + r
at both ends (the segment is convex), and robot j does the same on the other
side, so dist(S_i', S_j') >= 2 r whatever each does within its half. Braking
always qualifies (S_i' is part of S_i), so a safe command always exists; an
obstacle disk (c, rho) is the same with c_j = c and clearance r + rho.

Pairs farther apart than `braking_reach` cannot break the invariant in one
step (each new segment lies within v_max dt + s(v_max) of its robot), so each
robot needs only the positions and velocities of robots within that reach.
Neighbours' velocities are what the robot senses; `velocities_from_positions`
recovers them exactly from two consecutive pose samples of the semi-implicit step.
"""
from __future__ import annotations

import numpy as np

from gpg_core.dynamics import Dynamics, clip_norm
from gpg_core.neighbors import gather_rows, nearest_within

MARGIN = 1e-6  # m kept in hand against rounding
BISECTIONS = 24  # halvings of the way from braking to the proposal
MAX_NEIGHBOURS = 48  # robots checked per robot: more than fit within braking_reach in any real crowd
MAX_OBSTACLES = 8  # nearest obstacle disks the safety filter checks per robot


def stopping_distance(speed, a_max: float, dt: float):
    """s(u) of the module docstring, m, for speeds u (m/s, array)."""
    speed = np.asarray(speed, dtype=np.float64)
    steps = np.floor(speed / (a_max * dt))
    return dt * (steps * speed - a_max * dt * steps * (steps + 1) / 2)


def braking_reach(dynamics: Dynamics, robot_radius: float) -> float:
    """Distance (m) beyond which two robots cannot break the invariant in one step: 2 r + 2 (v_max dt + s(v_max))."""
    travel = dynamics.v_max * dynamics.dt + float(stopping_distance(dynamics.v_max, dynamics.a_max, dynamics.dt))
    return 2 * robot_radius + 2 * travel + MARGIN


def braking_segment_ends(positions, velocities, dynamics: Dynamics):
    """End points p + s(|v|) v / |v| (m) of the braking segments of robots at `positions` [..., 2]."""
    speed = np.linalg.norm(velocities, axis=-1)
    reach = stopping_distance(speed, dynamics.a_max, dynamics.dt) / np.maximum(speed, 1e-12)
    return positions + velocities * reach[..., None]


def closest_points(a0, a1, b0, b1):
    """Closest points (c_a, c_b) of segments [a0, a1] and [b0, b1] ([..., 2] each, points allowed)."""
    da, db, offset = a1 - a0, b1 - b0, a0 - b0
    aa, bb = (da * da).sum(-1), (db * db).sum(-1)
    ab, a_off, b_off = (da * db).sum(-1), (da * offset).sum(-1), (db * offset).sum(-1)
    denominator = aa * bb - ab * ab
    # Parameter on a of the closest points of the two lines (0 for parallel or point segments),
    # then the best parameter on b for it, then the best on a for that b, each clamped to [0, 1].
    s = np.where(denominator > 1e-12, (ab * b_off - bb * a_off) / np.where(denominator > 1e-12, denominator, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = np.where(bb > 1e-12, (ab * s + b_off) / np.where(bb > 1e-12, bb, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    s = np.where(aa > 1e-12, (ab * t - a_off) / np.where(aa > 1e-12, aa, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    return a0 + da * s[..., None], b0 + db * t[..., None]


def _halfplanes(dynamics: Dynamics, robot_radius: float, positions, velocities, rows, obstacles):
    """Normals [B, Q, C, 2], bounds [B, Q, C] and valid [B, Q, C] of robots `rows`' constraints."""
    own = positions[:, rows]
    own_end = braking_segment_ends(own, velocities[:, rows], dynamics)
    near = nearest_within(own, positions, MAX_NEIGHBOURS, braking_reach(dynamics, robot_radius), exclude=rows)
    other = gather_rows(positions, near.index)
    other_end = braking_segment_ends(other, gather_rows(velocities, near.index), dynamics)
    c_own, c_other = closest_points(own[:, :, None], own_end[:, :, None], other, other_end)
    normal = _unit(c_own - c_other, own[:, :, None] - other)
    bound = np.einsum("bqcd,bqcd->bqc", normal, (c_own + c_other) / 2) + robot_radius + MARGIN
    normals, bounds, valid = [normal], [bound], [near.valid]
    if obstacles is not None and obstacles.shape[1]:
        reach = braking_reach(dynamics, robot_radius) / 2 + float(obstacles[..., 2].max())
        near_disks = nearest_within(own, obstacles[..., :2], min(obstacles.shape[1], MAX_OBSTACLES), reach)
        disk = gather_rows(obstacles, near_disks.index)
        c_own, _ = closest_points(own[:, :, None], own_end[:, :, None], disk[..., :2], disk[..., :2])
        normal = _unit(c_own - disk[..., :2], own[:, :, None] - disk[..., :2])
        bound = np.einsum("bqcd,bqcd->bqc", normal, disk[..., :2]) + disk[..., 2] + robot_radius + MARGIN
        normals.append(normal)
        bounds.append(bound)
        valid.append(near_disks.valid)
    return np.concatenate(normals, 2), np.concatenate(bounds, 2), np.concatenate(valid, 2)


def _unit(offset, fallback):
    """offset / |offset|, or the fallback direction where the offset vanishes.

    A vanishing offset means overlapping segments, which only a broken invariant
    (e.g. starts closer than 2 r) produces: the centres' direction still pushes apart.
    """
    length = np.linalg.norm(offset, axis=-1, keepdims=True)
    offset = np.where(length > 1e-9, offset, fallback)
    return offset / np.maximum(np.linalg.norm(offset, axis=-1, keepdims=True), 1e-12)


def keep_braking_segments_apart(dynamics: Dynamics, robot_radius: float, positions, velocities, next_velocity,
                                rows=None, obstacles=None):
    """The next velocities (m/s) nearest `next_velocity` [B, Q, 2] along the way to braking that keep the invariant.

    Args:
        positions, velocities: [B, N, 2] every robot as robot i senses them, m and m/s.
        next_velocity: [B, Q, 2] proposed velocities after the step of robots `rows`
            (within v_max and one step of a_max of their current velocity).
        obstacles: [B, M, 3] disks (x, y, r), m, or None.
    Returns:
        [B, Q, 2]: the proposal where its next braking segment lies in every
        half-plane, otherwise v_b + l (proposal - v_b) with l found by bisection
        (BISECTIONS halvings, l = 0 being full braking v_b, which qualifies
        while the invariant holds). Bisection rather than a few fixed shares:
        the output then moves by ~2^-BISECTIONS when the input moves by a
        rounding error, so a per-robot evaluation stays equal to a batched one.
    """
    rows = np.arange(positions.shape[1]) if rows is None else np.asarray(rows, dtype=np.int64)
    own, own_velocity = positions[:, rows], velocities[:, rows]
    normals, bounds, valid = _halfplanes(dynamics, robot_radius, positions, velocities, rows, obstacles)
    braking = own_velocity - clip_norm(own_velocity, dynamics.a_max * dynamics.dt)

    def safe(share):  # [B, Q] bool: the velocity at `share` [B, Q] of the way keeps every half-plane
        candidate = braking + share[..., None] * (next_velocity - braking)
        start = own + dynamics.dt * candidate
        end = braking_segment_ends(start, candidate, dynamics)
        inside = [np.einsum("bqcd,bqd->bqc", normals, point) >= bounds for point in (start, end)]
        return ((inside[0] & inside[1]) | ~valid).all(axis=-1)

    low, high = np.zeros(own.shape[:2]), np.ones(own.shape[:2])
    done = safe(high)
    low = np.where(done, high, low)
    if not done.all():
        for _ in range(BISECTIONS):
            middle = (low + high) / 2
            ok = safe(middle)
            low, high = np.where(ok, middle, low), np.where(ok, high, middle)
    return braking + low[..., None] * (next_velocity - braking)


def velocities_from_positions(previous, current, interval: float):
    """Velocities (m/s) of robots seen at `previous` and then `current` positions [..., 2] `interval` s apart.

    Exact for the semi-implicit step (p' = p + dt v') when interval = dt; NaN rows
    (robots not seen both times) give zero.
    """
    velocity = (np.asarray(current) - np.asarray(previous)) / interval
    return np.where(np.isfinite(velocity), velocity, 0.0)
