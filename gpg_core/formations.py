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


def _polyline(vertices: np.ndarray, count: int, spacing: float) -> np.ndarray:
    """`count` points at equal arc length along a polyline scaled to arc spacing >= `spacing`."""
    segments = np.diff(vertices, axis=0)
    lengths = np.linalg.norm(segments, axis=1)
    total = lengths.sum()
    scale = spacing * max(count - 1, 1) / total
    vertices, lengths = vertices * scale, lengths * scale
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    arc = np.linspace(0.0, cumulative[-1], count)
    segment = np.clip(np.searchsorted(cumulative, arc, side="right") - 1, 0, len(lengths) - 1)
    share = (arc - cumulative[segment]) / lengths[segment]
    return vertices[segment] + share[:, None] * (vertices[segment + 1] - vertices[segment])


def _filled_square(count: int, spacing: float) -> np.ndarray:
    return start_block(count, spacing)


def _disk_cluster(count: int, spacing: float) -> np.ndarray:
    """`count` hexagonally packed points nearest to the centre."""
    side = math.ceil(math.sqrt(count)) + 4
    i, j = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
    points = np.stack([i + 0.5 * (j % 2), j * math.sqrt(3) / 2], -1).reshape(-1, 2) * spacing
    order = np.argsort(np.linalg.norm(points, axis=1), kind="stable")
    return points[order[:count]]


def formation(shape: str, count: int, spacing: float = 0.5, seed: int = 0) -> np.ndarray:
    """[count, 2] goal points of a shape, centred on its bounding box, pairwise >= spacing (m)."""
    rng = np.random.default_rng(seed)
    if shape == "ring":
        radius = max(count * spacing / (2 * math.pi) * 1.05, spacing)
        angle = np.linspace(0, 2 * math.pi, count, endpoint=False)
        points = radius * np.stack([np.cos(angle), np.sin(angle)], -1)
    elif shape == "bar":
        rows = max(1, min(4, count // 8))
        per_row = math.ceil(count / rows)
        index = np.arange(count)
        points = np.stack([index % per_row, index // per_row], -1) * spacing * np.array([1.0, 1.5])
    elif shape == "chevron":
        half = count // 2
        arm = _polyline(np.array([[0.0, 0.0], [1.0, 1.0]]), count - half, spacing * 1.2)
        other = _polyline(np.array([[0.0, 0.0], [1.0, -1.0]]), half + 1, spacing * 1.2)[1:]
        points = np.concatenate([arm, other])
    elif shape == "grid":
        points = _filled_square(count, spacing * 1.6)
    elif shape == "two_groups":
        first = _filled_square(count - count // 2, spacing)
        second = _filled_square(count // 2, spacing)
        width = first[:, 1].max() - first[:, 1].min() + 4.0
        points = np.concatenate([first + [0.0, width / 2], second - [0.0, width / 2]])
    elif shape == "cross":
        arm_count = count // 4
        counts = [arm_count] * 3 + [count - 3 * arm_count]
        directions = [(1, 0), (0, 1), (-1, 0), (0, -1)]
        arms = [_polyline(np.array([[0.0, 0.0], d]), c + 1, spacing * 1.2)[1:] for d, c in zip(directions, counts)]
        points = np.concatenate(arms)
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
    robot_radius: float = 0.1, start_spacing: float = START_SPACING,
) -> Scenario:
    """Start block at the origin, formation `shape` to its +x side at gap FORMATION_GAPS[distance]."""
    if distance not in FORMATION_GAPS:
        raise ValueError(f"unknown distance {distance!r}, expected one of {list(FORMATION_GAPS)}")
    starts = start_block(count, start_spacing)
    goals = formation(shape, count, goal_spacing, seed)
    shift = starts[:, 0].max() + FORMATION_GAPS[distance] - goals[:, 0].min()
    return Scenario(
        name=f"{distance}-{shape}-{count}",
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
