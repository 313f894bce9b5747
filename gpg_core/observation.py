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

Goal selection `assigned` (the default, gpg_core.assignment) shows first the goal
robot n holds in the decentralised assignment, then its nearest other goals:
the observation is built from what the assignment chose. Goal selection `nearest`
is the paper's plain rule. (A third, `unclaimed`, a greedy matching of each robot
and the robots it senses to its nearest goals, was retired: no shipped policy and
no variant of the paper used it once the swap assignment existed.)

Everything here is numpy so the robot agent can run it without torch.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from gpg_core.detour import bend_around_obstacles
from gpg_core.assignment.spares import HOLD, held_goals, standby_points
from gpg_core.neighbors import gather_rows, nearest_within

GOAL_SELECTIONS = ("assigned", "nearest")
RETIRED_FIELDS = ("claim_robots", "memory_goals", "target_bonus")  # of goal selection `unclaimed`, read and
# ignored in policy.json files written before it was retired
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
        hold_radius: a goal counts as held while a robot stands this close to it.
        goal_selection: "assigned" (default: own goal of the assignment first,
            gpg_core.assignment) or "nearest" (paper).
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
    hold_radius: float = 0.2
    goal_selection: str = "assigned"
    detour_clearance: float = 0.0
    include_velocity: bool = False
    v_max: float = 1.0

    def __post_init__(self) -> None:
        if self.goal_selection not in GOAL_SELECTIONS:
            raise ValueError(f"goal_selection {self.goal_selection!r}, expected one of {GOAL_SELECTIONS}")

    @classmethod
    def from_dict(cls, data: dict) -> "ObservationSpec":
        """From policy.json, whose older files also list the retired fields of goal selection `unclaimed`."""
        return cls(**{key: value for key, value in data.items() if key not in RETIRED_FIELDS})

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


def observe(
    spec: ObservationSpec,
    positions: np.ndarray,
    goals: np.ndarray,
    obstacles: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    rows: np.ndarray | None = None,
    held: np.ndarray | None = None,
) -> np.ndarray:
    """Observations of robots `rows` (default all) given everything they could sense.

    Args:
        positions: [B, N, 2] all robot positions, m (a robot only uses those
            within `sense_radius` of itself).
        goals: [B, G, 2] goal positions, m.
        obstacles: [B, M, 3] disks (x, y, r), m, or None.
        velocities: [B, N, 2] m/s, required when `spec.include_velocity`.
        rows: [Q] indices of the observing robots; default all N.
        held: [B, Q] the goal each observing robot holds in the assignment (goal
            selection `assigned`; -1: none, a spare), see gpg_core.assignment.
    Returns:
        [B, Q, F] float64 with F = spec.size.
    """
    batch, num_robots, _ = positions.shape
    rows = np.arange(num_robots) if rows is None else np.asarray(rows, dtype=np.int64)
    own = positions[:, rows]  # B x Q x 2
    scale = spec.feature_scale
    parts = []

    sensed = nearest_within(own, positions, spec.n_robots, spec.sense_radius, exclude=rows)
    disks = _sensed_disks(spec, own, obstacles, DETOUR_DISKS) if spec.detour_clearance > 0 else None
    parts.append(_goal_features(spec, own, goals, held, disks))

    robot_rel = gather_rows(positions, sensed.index[..., : spec.n_robots]) - own[:, :, None]
    parts.append(_with_presence(saturate(robot_rel, scale), sensed.valid[..., : spec.n_robots]))

    if spec.n_obstacles:
        parts.append(_obstacle_features(spec, own, obstacles, batch))
    if spec.include_velocity:
        if velocities is None:
            raise ValueError("this observation includes own velocity; pass velocities [B, N, 2]")
        parts.append(velocities[:, rows] / spec.v_max)
    return np.concatenate([p.reshape(batch, len(rows), -1) for p in parts], axis=-1)


def _goal_features(spec, own, goals, held, disks):
    if spec.goal_selection == "assigned":
        return _assigned_goal_features(spec, own, goals, held, disks)
    chosen = nearest_within(own, goals, spec.n_goals)
    rel = _around(spec, gather_rows(goals, chosen.index) - own[:, :, None], disks)
    return _with_presence(saturate(rel, spec.feature_scale), chosen.valid)


def _assigned_goal_features(spec, own, goals, held, disks):
    """Own goal of the assignment first, then the nearest other goals. A robot with no goal of its own (a
    spare: more robots than goals) sees its stand-by point first (gpg_core.assignment.spares), then the nearest
    goals.
    """
    if held is None:
        raise ValueError("goal selection 'assigned' needs the goals held (gpg_core.assignment)")
    own_goal = held_goals(held, goals.shape[1])  # B x Q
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
    if spare.any():  # (most steps of most robots hold a goal: the stand-by points are not worked out then)
        holding = (np.asarray(held) == HOLD)[..., None]  # waiting for its first plan: where it stands
        targets[..., 0, :] = np.where(spare[..., None], np.where(holding, own, standby_points(own, goals)),
                                      targets[..., 0, :])
    rel = _around(spec, targets - own[:, :, None], disks)
    return _with_presence(saturate(rel, spec.feature_scale), present)


def _around(spec, relative_goals, disks):
    """Goal vectors bent around the sensed disks when the spec asks for it."""
    if disks is None:
        return relative_goals
    return bend_around_obstacles(relative_goals, disks[0], disks[1], spec.detour_clearance)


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
