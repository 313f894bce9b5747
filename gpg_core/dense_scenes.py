"""Dense scenes: robots that start among their goals, or spread over the field with them.

The formation suite (gpg_core.formations) moves a compact block to a shape some
metres away; here the robots start spread out, so a good assignment sends most of
them a short way and a poor one sends them across the field. Every scene fills a
square field of side L = sqrt(N) * FIELD_CELL (m), goals pairwise >= 1 m apart
and starts >= 0.5 m apart (dart throwing), and lists robots and goals in random
order, so that robot n's goal n of the list says nothing about where it is.

Kinds (`DENSE_KINDS`):
- uniform: starts and goals uniform over the field.
- gaussian: starts normal about the field's centre (sigma L / 5), goals uniform.
- clusters: starts in 4 round clusters about the quadrants' centres, goals in 4 about the edges'
  midpoints.
- circle: starts evenly on the field's inscribed circle, goals uniform inside it.
- two_lines: starts on a vertical line, goals on a parallel line L / 2 away.
- halves: starts uniform over a square of side L left of the middle, goals their mirror images right of it
  (x -> -x), so every robot crosses the middle.
"""
from __future__ import annotations

import math

import numpy as np

from gpg_core.formations import GOAL_SPACING, START_SPACING
from gpg_core.scenario import Scenario

DENSE_KINDS = ("uniform", "gaussian", "clusters", "circle", "two_lines", "halves")
FIELD_CELL = 1.6  # m of field side per sqrt(robot): goals 1 m apart fill about 40 % of it
CLUSTERS = 4


def spaced_points(count: int, draw, spacing: float, rng: np.random.Generator, attempts: int = 200) -> np.ndarray:
    """[count, 2] points from `draw(rng, n) -> [n, 2]`, each kept only when >= `spacing` (m) from those kept
    before (dart throwing on a hash grid of cell `spacing`). Raises ValueError when `attempts` draws of
    `count` candidates do not fill it (the region is too small for the spacing)."""
    kept: list[np.ndarray] = []
    grid: dict[tuple[int, int], list[int]] = {}
    for _ in range(attempts):
        for point in draw(rng, count):
            cell = (int(math.floor(point[0] / spacing)), int(math.floor(point[1] / spacing)))
            near = [kept[i] for dx in (-1, 0, 1) for dy in (-1, 0, 1) for i in grid.get((cell[0] + dx, cell[1] + dy), [])]
            if near and np.min(np.linalg.norm(np.asarray(near) - point, axis=1)) < spacing:
                continue
            grid.setdefault(cell, []).append(len(kept))
            kept.append(point)
            if len(kept) == count:
                return np.asarray(kept)
    raise ValueError(f"could not place {count} points {spacing} m apart")


def _square(side: float):
    return lambda rng, n: rng.uniform(-side / 2, side / 2, (n, 2))


def _disk(radius: float, centre=(0.0, 0.0)):
    def draw(rng, n):
        angle, share = rng.uniform(0, 2 * math.pi, n), np.sqrt(rng.uniform(0, 1, n))
        return np.asarray(centre) + radius * share[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    return draw


def _clusters(count: int, spacing: float, centres: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """`count` points `spacing` (m) apart in round clusters about `centres` [C, 2], m (cluster_radius)."""
    radius = cluster_radius(count, spacing)
    sizes = [count // len(centres) + (1 if c < count % len(centres) else 0) for c in range(len(centres))]
    return np.concatenate([spaced_points(size, _disk(radius, centre), spacing, rng)
                           for centre, size in zip(centres, sizes)])


def cluster_radius(count: int, spacing: float) -> float:
    """m: a disk that takes count / CLUSTERS points `spacing` apart with twice the area they need packed."""
    return spacing * math.sqrt(2.0 * count / CLUSTERS / math.pi) * 1.3


def dense_scenario(kind: str, count: int, seed: int = 0, robot_radius: float = 0.1,
                   goal_count: int | None = None) -> Scenario:
    """A dense scene of `count` robots and `goal_count` goals (default `count`; see the module docstring), named
    '<kind>-<count>-s<seed>' or '<kind>-<count>x<goal_count>-s<seed>'. The field is sized for the larger."""
    if kind not in DENSE_KINDS:
        raise ValueError(f"unknown dense scene {kind!r}, expected one of {DENSE_KINDS}")
    rng = np.random.default_rng(seed)
    goal_count = count if goal_count is None else goal_count
    larger = max(count, goal_count)
    side = math.sqrt(larger) * FIELD_CELL
    if kind == "uniform":
        starts = spaced_points(count, _square(side), START_SPACING, rng)
        goals = spaced_points(goal_count, _square(side), GOAL_SPACING, rng)
    elif kind == "gaussian":
        starts = spaced_points(count, lambda r, n: r.normal(0.0, side / 5, (n, 2)), START_SPACING, rng)
        goals = spaced_points(goal_count, _square(side), GOAL_SPACING, rng)
    elif kind == "clusters":  # starts about the field's quadrant centres, goals about its edge midpoints
        quarter = max(side / 4, 1.1 * cluster_radius(larger, GOAL_SPACING) * math.sqrt(2))
        jitter = lambda: rng.uniform(-0.1, 0.1, (CLUSTERS, 2)) * quarter
        corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.float64) * quarter
        edges = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64) * quarter * math.sqrt(2)
        starts = _clusters(count, START_SPACING, corners + jitter(), rng)
        goals = _clusters(goal_count, GOAL_SPACING, edges + jitter(), rng)
    elif kind == "circle":
        radius = max(side / 2, START_SPACING / (2 * math.sin(math.pi / count)))  # neighbours a chord >= 0.5 m apart
        angle = 2 * math.pi * np.arange(count) / count
        starts = radius * np.stack([np.cos(angle), np.sin(angle)], -1)
        goals = spaced_points(goal_count, _disk(radius - GOAL_SPACING / 2), GOAL_SPACING, rng)
    elif kind == "halves":
        left = lambda r, n: np.stack([r.uniform(-side - GOAL_SPACING / 2, -GOAL_SPACING / 2, n),
                                      r.uniform(-side / 2, side / 2, n)], -1)
        starts = spaced_points(count, left, GOAL_SPACING, rng)
        goals = (starts * np.array([-1.0, 1.0]) if goal_count == count else
                 spaced_points(goal_count, left, GOAL_SPACING, rng) * np.array([-1.0, 1.0]))
    else:  # two_lines
        length = max(larger * GOAL_SPACING, side)
        starts = np.stack([np.full(count, -side / 4), np.linspace(-length / 2, length / 2, count)], -1)
        goals = np.stack([np.full(goal_count, side / 4), np.linspace(-length / 2, length / 2, goal_count)], -1)
    counts = f"{count}" if goal_count == count else f"{count}x{goal_count}"
    return Scenario(name=f"{kind}-{counts}-s{seed}", starts=starts[rng.permutation(count)],
                    goals=goals[rng.permutation(goal_count)], robot_radius=robot_radius, goal_radius=0.1)
