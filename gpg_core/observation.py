"""Per-robot observation x_n = [G_n, R_n, O_n (, v_n)] of the seed paper, in numpy.

Robot n observes, in the world frame and relative to itself:
  G: its `n_goals` candidate goals (paper: the n nearest goals),
  R: its `n_robots` nearest robots within `sense_radius` (paper: n-hat),
  O: its `n_obstacles` nearest obstacle surfaces within `sense_radius` (n-tilde),
  v: its own velocity / v_max (point-mass dynamics only).

Every relative vector r is saturated, `sat(r) = r / s * min(1, s / |r|)` with
s = `feature_scale` (m): linear near the robot, a unit direction beyond s. This
keeps the input distribution the same whether goals are 2 m away (training) or
40 m away (large formations), the scale robustness of the paper's Fig. 3.
Each entry carries a presence flag (1 = seen, 0 = padding).

Goal selection `unclaimed` (the default, beyond the paper): robot n runs a
greedy nearest-pair matching between itself plus the robots it senses and its
`n_goals + claim_robots` nearest goals, then keeps the nearest goals not
matched to another robot. A goal held by a robot standing on it is thus never
a candidate for anyone else, and robots leaving a compact block spread over
distinct goals. Each robot also remembers up to `memory_goals` goals it has
seen held by another robot (forgotten when seen free again), so that a goal
that has left its sensing radius is not taken for free again: without it,
robots in a large formation dither between goals they keep rediscovering.
It uses only the goal list and what robot n senses and has sensed.
Goal selection `assigned` (gpg_core.goal_swap) shows first the goal robot n
holds in the decentralised swap assignment, then its nearest other goals.
Goal selection `nearest` is the paper's plain rule.

Everything here is numpy so the robot agent can run it without torch.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from gpg_core.detour import bend_around_obstacles
from gpg_core.goal_swap import held_goals, initial_goals, standby_points
from gpg_core.neighbors import gather_rows, nearest_within

GOAL_SELECTIONS = ("unclaimed", "assigned", "nearest")
DETOUR_DISKS = 8  # sensed disks the goal detour takes into account


@dataclass(frozen=True)
class ObservationSpec:
    """Sizes and radii of the observation (all lengths in m).

    Attributes:
        n_goals: candidate goals observed (paper's n).
        n_robots: nearest sensed robots observed (paper's n-hat).
        n_obstacles: nearest sensed obstacles observed (paper's n-tilde).
        sense_radius: robots and obstacle surfaces farther than this are not sensed.
        feature_scale: saturation distance s of relative vectors.
        claim_robots: sensed robots taken into account by the goal matching.
        memory_goals: goals seen held that a robot remembers (0: no memory).
        hold_radius: a goal is held while another robot is this close to it.
        target_bonus: in the goal matching, a robot counts its current target
            this much nearer than it is (hysteresis: moving 0.1 m must not
            hand the target to a neighbour and back).
        goal_selection: "unclaimed" (default), "assigned" (own goal of the swap
            assignment first, gpg_core.goal_swap) or "nearest" (paper).
        detour_clearance: when > 0, goal vectors blocked by sensed obstacle disks
            are bent around them (gpg_core.detour), disks inflated by this much
            (m, robot radius + margin); 0: the goals' own vectors (paper).
        include_velocity: append own velocity / v_max (point-mass dynamics).
        v_max: speed normalising the velocity feature, m/s.
    """

    n_goals: int = 3
    n_robots: int = 3
    n_obstacles: int = 0
    sense_radius: float = 3.0
    feature_scale: float = 1.0
    claim_robots: int = 16
    memory_goals: int = 32
    hold_radius: float = 0.2
    target_bonus: float = 0.5
    goal_selection: str = "unclaimed"
    detour_clearance: float = 0.0
    include_velocity: bool = False
    v_max: float = 1.0

    def __post_init__(self) -> None:
        if self.goal_selection not in GOAL_SELECTIONS:
            raise ValueError(f"goal_selection {self.goal_selection!r}, expected one of {GOAL_SELECTIONS}")

    @property
    def size(self) -> int:
        """Feature count F of one robot's observation."""
        return 3 * (self.n_goals + self.n_robots + self.n_obstacles) + (2 if self.include_velocity else 0)

    def to_dict(self) -> dict:
        return asdict(self)


def saturate(relative: np.ndarray, scale: float) -> np.ndarray:
    """sat(r) = r / s * min(1, s / |r|) over the last axis (length 2): |sat(r)| <= 1."""
    norm = np.linalg.norm(relative, axis=-1, keepdims=True)
    return relative / np.maximum(norm, scale)


def claimed_by_others(costs: np.ndarray) -> np.ndarray:
    """Greedy nearest-pair matching of rows (robots) to columns (goals).

    Args:
        costs: [..., R, C] distances (m), row 0 = the observing robot, inf for
            robots that are not sensed.
    Returns:
        [..., C] bool, True for goals matched to a robot other than row 0.

    Repeatedly takes the globally closest remaining (robot, goal) pair, as a
    sequential auction would; ties go to the lower index.
    """
    *lead, rows, cols = costs.shape
    work = costs.reshape(-1, rows, cols).copy()
    claimed = np.zeros((work.shape[0], cols), dtype=bool)
    batch = np.arange(work.shape[0])
    for _ in range(min(rows, cols)):
        flat = np.argmin(work.reshape(work.shape[0], -1), axis=1)
        row, col = np.divmod(flat, cols)
        found = np.isfinite(work[batch, row, col])
        claimed[batch, col] |= found & (row > 0)
        work[batch, row, :] = np.inf
        work[batch, :, col] = np.inf
    return claimed.reshape(*lead, cols)


def observe(
    spec: ObservationSpec,
    positions: np.ndarray,
    goals: np.ndarray,
    obstacles: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    rows: np.ndarray | None = None,
    memory: np.ndarray | None = None,
) -> np.ndarray:
    """Observations of robots `rows` (default all) given everything they could sense.

    Args:
        positions: [B, N, 2] all robot positions, m (a robot only uses those
            within `sense_radius` of itself).
        goals: [B, G, 2] goal positions, m.
        obstacles: [B, M, 3] disks (x, y, r), m, or None.
        velocities: [B, N, 2] m/s, required when `spec.include_velocity`.
        rows: [Q] indices of the observing robots; default all N.
        memory: GoalMemory from `empty_goal_memory`, updated in place. None: no memory.
    Returns:
        [B, Q, F] float64 with F = spec.size.
    """
    batch, num_robots, _ = positions.shape
    rows = np.arange(num_robots) if rows is None else np.asarray(rows, dtype=np.int64)
    own = positions[:, rows]  # B x Q x 2
    scale = spec.feature_scale
    parts = []

    claimers = min(spec.claim_robots, num_robots - 1) if spec.goal_selection == "unclaimed" else 0
    sensed_count = max(spec.n_robots, claimers)  # no padding beyond the robots that exist
    sensed = nearest_within(own, positions, sensed_count, spec.sense_radius, exclude=rows)
    disks = _sensed_disks(spec, own, obstacles, DETOUR_DISKS) if spec.detour_clearance > 0 else None
    parts.append(_goal_features(spec, own, positions, goals, sensed, memory, disks))

    robot_rel = gather_rows(positions, sensed.index[..., : spec.n_robots]) - own[:, :, None]
    parts.append(_with_presence(saturate(robot_rel, scale), sensed.valid[..., : spec.n_robots]))

    if spec.n_obstacles:
        parts.append(_obstacle_features(spec, own, obstacles, batch))
    if spec.include_velocity:
        if velocities is None:
            raise ValueError("this observation includes own velocity; pass velocities [B, N, 2]")
        parts.append(velocities[:, rows] / spec.v_max)
    return np.concatenate([p.reshape(batch, len(rows), -1) for p in parts], axis=-1)


@dataclass
class GoalMemory:
    """What each robot remembers between steps (ids into the goal list, -1 = none).

    Attributes:
        held: [B, Q, memory_goals] goals seen held by another robot.
        target: [B, Q] the goal it headed for last step (goal selection `unclaimed`); it stays the first
            candidate while it stays free, so a robot does not switch between
            goals of equal merit from one step to the next.
        assigned: [B, Q] the goal it holds in the swap assignment (goal
            selection `assigned`; -1: none), see gpg_core.goal_swap.
    """

    held: np.ndarray
    target: np.ndarray
    assigned: np.ndarray


def empty_goal_memory(spec: ObservationSpec, batch: int, robots: int, rows: np.ndarray | None = None) -> GoalMemory:
    """No goal seen held yet, no target yet; robot n (of `rows`, default 0..robots-1) holds goal n."""
    rows = np.arange(robots) if rows is None else np.asarray(rows, dtype=np.int64)
    return GoalMemory(np.full((batch, robots, spec.memory_goals), -1, dtype=np.int64),
                      np.full((batch, robots), -1, dtype=np.int64),
                      np.broadcast_to(initial_goals(rows), (batch, robots)).copy())


def _goal_features(spec, own, positions, goals, sensed, memory, disks):
    if spec.goal_selection == "assigned":
        return _assigned_goal_features(spec, own, goals, memory, disks)
    if spec.goal_selection == "nearest":
        chosen = nearest_within(own, goals, spec.n_goals)
        rel = _around(spec, gather_rows(goals, chosen.index) - own[:, :, None], disks)
        return _with_presence(saturate(rel, spec.feature_scale), chosen.valid)
    remembered = 0 if memory is None else memory.held.shape[-1]
    wanted = min(spec.n_goals + spec.claim_robots + remembered, goals.shape[1])
    candidates = nearest_within(own, goals, max(spec.n_goals, wanted))
    goal_xy = gather_rows(goals, candidates.index)  # B x Q x C x 2
    claimers = np.concatenate([own[:, :, None], gather_rows(positions, sensed.index[..., : spec.claim_robots])], 2)
    claimer_valid = np.concatenate([np.ones_like(sensed.valid[..., :1]), sensed.valid[..., : spec.claim_robots]], 2)
    costs = np.linalg.norm(claimers[:, :, :, None] - goal_xy[:, :, None], axis=-1)  # B x Q x R x C
    costs = np.where(claimer_valid[..., None] & candidates.valid[:, :, None], costs, np.inf)
    if memory is not None:
        costs[..., 0, :] -= spec.target_bonus * (candidates.index == memory.target[..., None])
    claimed = claimed_by_others(costs)
    free = candidates.valid & ~claimed
    rank = (~free).astype(np.int64)  # free first, then nearest first (stable sort)
    if memory is not None:
        in_memory = (candidates.index[..., :, None] == memory.held[..., None, :]).any(-1)
        free &= ~in_memory
        held = costs[..., 1:, :].min(axis=-2, initial=np.inf) <= spec.hold_radius  # another robot stands on it
        seen = candidates.valid & (candidates.distance <= known_radius(spec, sensed))
        _remember_held_goals(spec, own, goals, memory.held, candidates, seen, held, in_memory)
        rank = 2 * (~free).astype(np.int64) - (free & (candidates.index == memory.target[..., None]))
    order = np.argsort(rank, axis=-1, kind="stable")[..., : spec.n_goals]
    if memory is not None:
        first = np.take_along_axis(candidates.index, order[..., :1], -1)[..., 0]
        memory.target[...] = np.where(np.take_along_axis(free, order[..., :1], -1)[..., 0], first, -1)
    rel = _around(spec, np.take_along_axis(goal_xy, order[..., None], axis=2) - own[:, :, None], disks)
    return _with_presence(saturate(rel, spec.feature_scale), np.take_along_axis(free, order, axis=-1))


def _assigned_goal_features(spec, own, goals, memory, disks):
    """Own goal of the swap assignment first, then the nearest other goals.

    A robot with no goal of its own (a spare: more robots than goals) sees its stand-by point first
    (goal_swap.standby_points: where it is, or STANDBY_DISTANCE short of its nearest goal), then the
    nearest goals. A spare in a holder's way is nearer to that goal and takes it over
    (goal_swap.proposals). Standing by 0.5 m off the nearest goal instead, spares kept holders 0.4 m
    short of their goals (uniform 110 robots / 100 goals: 0.97 covered in 60 s; standing still: 1.000 at
    1.71 x CAPT).
    """
    if memory is None:
        raise ValueError("goal selection 'assigned' needs the goal memory (empty_goal_memory)")
    own_goal = held_goals(memory.assigned, goals.shape[1])  # B x Q
    candidates = nearest_within(own, goals, spec.n_goals + 1)  # padded when there are fewer goals
    others = candidates.valid & (candidates.index != own_goal[..., None])
    order = np.argsort(~others, axis=-1, kind="stable")[..., : spec.n_goals - 1]
    index = np.concatenate([np.maximum(own_goal, 0)[..., None], np.take_along_axis(candidates.index, order, -1)], -1)
    present = np.concatenate([(own_goal >= 0)[..., None], np.take_along_axis(others, order, -1)], -1)
    spare = own_goal < 0
    index = np.where(spare[..., None], np.concatenate([index[..., :1], candidates.index[..., : spec.n_goals - 1]], -1),
                     index)
    present = np.where(spare[..., None], np.concatenate([spare[..., None], candidates.valid[..., : spec.n_goals - 1]],
                                                        -1), present)
    targets = gather_rows(goals, index)
    targets[..., 0, :] = np.where(spare[..., None], standby_points(own, goals), targets[..., 0, :])
    rel = _around(spec, targets - own[:, :, None], disks)
    return _with_presence(saturate(rel, spec.feature_scale), present)


def _around(spec, relative_goals, disks):
    """Goal vectors bent around the sensed disks when the spec asks for it."""
    if disks is None:
        return relative_goals
    return bend_around_obstacles(relative_goals, disks[0], disks[1], spec.detour_clearance)


def known_radius(spec: ObservationSpec, sensed) -> np.ndarray:
    """[B, Q] distance (m) within which robot n knows for sure whether a goal is held.

    Robot n takes its `claim_robots` nearest sensed robots into account. When
    that list is full, the farthest of them, at d_c, bounds what it knows: a
    robot standing on a goal at distance r can only be missed if r + hold_radius
    > d_c. Otherwise every robot within `sense_radius` is known. Without this
    bound a robot in a dense crowd takes a held goal 2.5 m away for free (the
    robot holding it is not among its nearest 16), forgets it from its memory
    and circles back to it for ever.
    """
    claimers = sensed.distance[..., : spec.claim_robots]
    full = claimers.shape[-1] == spec.claim_robots and spec.claim_robots > 0
    limit = np.full(claimers.shape[:-1], spec.sense_radius - spec.hold_radius)
    if full:
        limit = np.minimum(limit, np.where(np.isfinite(claimers[..., -1]), claimers[..., -1], np.inf) - spec.hold_radius)
    return limit[..., None]


def _remember_held_goals(spec, own, goals, memory, candidates, seen, held, in_memory) -> None:
    """memory <- (memory - goals seen free now) + goals seen held now, the nearest `memory_goals` kept.

    A goal is seen held when a sensed robot stands within `hold_radius` of it
    (wherever it is), and seen free only when it lies within `known_radius`
    with no such robot.
    """
    seen_free = seen & ~held
    # Remembered goals among this step's candidates that are now seen free are forgotten.
    forget = (memory[..., :, None] == np.where(seen_free, candidates.index, -2)[..., None, :]).any(-1)
    kept = np.where(forget, -1, memory)
    new = np.where(candidates.valid & held & ~in_memory, candidates.index, -1)
    merged = np.concatenate([kept, new], axis=-1)  # B x Q x (H + C), no duplicates by construction
    distance = np.linalg.norm(gather_rows(goals, np.maximum(merged, 0)) - own[:, :, None], axis=-1)
    distance = np.where(merged >= 0, distance, np.inf)
    order = np.argsort(distance, axis=-1, kind="stable")[..., : memory.shape[-1]]
    memory[...] = np.take_along_axis(merged, order, axis=-1)


def _sensed_disks(spec, own, obstacles, count: int):
    """The `count` nearest disks whose surface lies within `sense_radius`: ([B, Q, count, 3]
    (x, y, rho) relative to each robot, m; [B, Q, count] presence)."""
    batch, robots = own.shape[:2]
    if obstacles is None or obstacles.shape[1] == 0:
        return np.zeros((batch, robots, 0, 3)), np.zeros((batch, robots, 0), dtype=bool)
    reach = spec.sense_radius + float(obstacles[..., 2].max())
    near = nearest_within(own, obstacles[..., :2], count, reach)
    disk = gather_rows(obstacles, near.index).copy()  # B x Q x n x 3
    disk[..., :2] -= own[:, :, None]
    seen = near.valid & (np.linalg.norm(disk[..., :2], axis=-1) - disk[..., 2] <= spec.sense_radius)
    return disk, seen


def _obstacle_features(spec, own, obstacles, batch):
    if obstacles is None or obstacles.shape[1] == 0:
        return np.zeros((batch, own.shape[1], spec.n_obstacles, 3))
    disk, seen = _sensed_disks(spec, own, obstacles, spec.n_obstacles)
    centre_rel = disk[..., :2]
    centre_dist = np.linalg.norm(centre_rel, axis=-1, keepdims=True)
    surface_rel = centre_rel * (1 - disk[..., 2:] / np.maximum(centre_dist, 1e-9))
    return _with_presence(saturate(surface_rel, spec.feature_scale), seen)


def _with_presence(relative: np.ndarray, present: np.ndarray) -> np.ndarray:
    """[..., n, 2] and [..., n] -> [..., n, 3] with zeros where absent."""
    relative = np.where(present[..., None], relative, 0.0)
    return np.concatenate([relative, present[..., None].astype(np.float64)], axis=-1)
