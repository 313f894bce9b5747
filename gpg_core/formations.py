"""Evaluation scenarios: a compact start block and goal formations at growing distance.

As in the paper's Fig. 3 and Fig. 5, robots start in a compact square block
and the goals form a shape placed at distance F1 < F2 < F3 from it: the gap
between the block's edge and the formation's bounding box is `FORMATION_GAPS`
(m). Every shape keeps its points pairwise at least `spacing` apart (checked;
the shape is scaled up if sampling ever brings two points closer).
"""
from __future__ import annotations

import math

import numpy as np

from gpg_core.scenario import Scenario, closest_pair

FORMATION_GAPS = {"F1": 2.0, "F2": 6.0, "F3": 12.0}  # m between block edge and formation box
START_SPACING = 0.5  # m between neighbours of the start block (compact, as in the paper)
GOAL_SPACING = 1.0  # m at least between goals: robots (0.2 m wide) can pass between held goals
SHAPES = ("ring", "bar", "chevron", "grid", "two_groups", "cross", "uniform", "clustered")


def start_block(num_robots: int, spacing: float = 0.5) -> np.ndarray:
    """[N, 2] square grid block centred on the origin, cell `spacing` (m)."""
    side = math.ceil(math.sqrt(num_robots))
    index = np.arange(num_robots)
    points = np.stack([index % side, index // side], -1).astype(np.float64) * spacing
    return points - points.mean(axis=0)


def _disk_cluster(count: int, spacing: float) -> np.ndarray:
    """`count` hexagonally packed points nearest to the centre."""
    side = math.ceil(math.sqrt(count)) + 4
    i, j = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
    points = np.stack([i + 0.5 * (j % 2), j * math.sqrt(3) / 2], -1).reshape(-1, 2) * spacing
    order = np.argsort(np.linalg.norm(points, axis=1), kind="stable")
    return points[order[:count]]


def _segment_distance(points: np.ndarray, a, b) -> np.ndarray:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    share = np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + share[:, None] * (b - a)), axis=1)


# Shapes as membership depth on [-1, 1]^2: a point belongs when depth >= 0.
SHAPE_DEPTH = {
    "ring": lambda p: np.minimum(np.linalg.norm(p, axis=1) - 0.55, 1.0 - np.linalg.norm(p, axis=1)),
    "bar": lambda p: np.minimum(1.0 - np.abs(p[:, 0]), 0.3 - np.abs(p[:, 1])),
    "chevron": lambda p: 0.22 - np.minimum(_segment_distance(p, (-0.8, 1.0), (0.5, 0.0)),
                                           _segment_distance(p, (0.5, 0.0), (-0.8, -1.0))),
    "grid": lambda p: 1.0 - np.abs(p).max(axis=1),
    "cross": lambda p: np.minimum(1.0 - np.abs(p).max(axis=1), 0.22 - np.abs(p).min(axis=1)),
}


def _lattice_shape(shape: str, count: int, spacing: float) -> np.ndarray:
    """`count` points of a square lattice of cell `spacing` inside a shape, the shape grown until they fit."""
    depth = SHAPE_DEPTH[shape]
    half = spacing
    while True:
        cells = int(np.ceil(half / spacing))
        axis = np.arange(-cells, cells + 1) * spacing
        points = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
        inside = depth(points / half)
        if (inside >= 0).sum() >= count:
            order = np.lexsort((points[:, 1], points[:, 0], -inside))  # deepest first, then by position
            return points[order[:count]]
        half *= 1.05


def formation(shape: str, count: int, spacing: float = GOAL_SPACING, seed: int = 0) -> np.ndarray:
    """[count, 2] goal points of a shape, centred on its bounding box, pairwise >= spacing (m)."""
    rng = np.random.default_rng(seed)
    if shape in SHAPE_DEPTH:
        points = _lattice_shape(shape, count, spacing)
    elif shape == "two_groups":
        first = start_block(count - count // 2, spacing)
        second = start_block(count // 2, spacing)
        width = first[:, 1].max() - first[:, 1].min() + 4.0
        points = np.concatenate([first + [0.0, width / 2], second - [0.0, width / 2]])
    elif shape == "uniform":
        side = math.ceil(math.sqrt(count * 2))
        cells = rng.permutation(side * side)[:count]
        cell = spacing * 1.6
        jitter = rng.uniform(-(cell - spacing) / 2, (cell - spacing) / 2, (count, 2))
        points = np.stack([cells % side, cells // side], -1) * cell + jitter
    elif shape == "clustered":
        clusters = 4
        sizes = [count // clusters] * (clusters - 1) + [count - (clusters - 1) * (count // clusters)]
        extent = math.sqrt(count) * spacing * 1.5
        centres = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=np.float64) * extent
        centres = centres + rng.uniform(-0.2, 0.2, centres.shape) * extent
        points = np.concatenate([_disk_cluster(size, spacing) + c for size, c in zip(sizes, centres)])
    else:
        raise ValueError(f"unknown formation {shape!r}, expected one of {SHAPES}")
    points = np.asarray(points, dtype=np.float64)
    closest = closest_pair(points)
    if closest is not None and closest[2] < spacing:
        points = points * (spacing / closest[2])
    lo, hi = points.min(axis=0), points.max(axis=0)
    return points - (lo + hi) / 2


def formation_scenario(
    shape: str, count: int, distance: str = "F2", goal_spacing: float = GOAL_SPACING, seed: int = 0,
    robot_radius: float = 0.1, start_spacing: float = START_SPACING, goal_count: int | None = None,
) -> Scenario:
    """Start block of `count` robots at the origin, formation `shape` of `goal_count` goals (default
    `count`) to its +x side at gap FORMATION_GAPS[distance]; named F2-ring-100, or F2-ring-110x100."""
    if distance not in FORMATION_GAPS:
        raise ValueError(f"unknown distance {distance!r}, expected one of {list(FORMATION_GAPS)}")
    goal_count = count if goal_count is None else goal_count
    starts = start_block(count, start_spacing)
    goals = formation(shape, goal_count, goal_spacing, seed)
    shift = starts[:, 0].max() + FORMATION_GAPS[distance] - goals[:, 0].min()
    return Scenario(
        name=f"{distance}-{shape}-{count}" + ("" if goal_count == count else f"x{goal_count}"),
        starts=starts,
        goals=goals + [shift, 0.0],
        robot_radius=robot_radius,
        goal_radius=0.1,
    )


def obstacle_scenario(shape: str, count: int, distance: str = "F2", num_obstacles: int = 4, seed: int = 0) -> Scenario:
    """A formation scenario with disk obstacles in the gap between block and formation."""
    scenario = formation_scenario(shape, count, distance, seed=seed)
    rng = np.random.default_rng(seed + 17)
    x_lo = scenario.starts[:, 0].max() + 1.0
    x_hi = scenario.goals[:, 0].min() - 1.0
    y_lo, y_hi = scenario.starts[:, 1].min(), scenario.starts[:, 1].max()
    disks = []
    for _ in range(num_obstacles):
        radius = rng.uniform(0.2, 0.5)
        centre = [rng.uniform(x_lo + radius, max(x_hi - radius, x_lo + radius)), rng.uniform(y_lo, y_hi)]
        disks.append([centre[0], centre[1], radius])
    scenario.obstacles = np.asarray(disks)
    scenario.name = f"{distance}-{shape}-{count}-obstacles"
    return scenario


def formation_suite(count: int, shapes=("ring", "bar", "chevron", "grid", "two_groups", "cross"), seed: int = 0) -> list[Scenario]:
    """Every shape at F1, F2 and F3."""
    return [formation_scenario(shape, count, distance, seed=seed) for shape in shapes for distance in FORMATION_GAPS]
