"""Batched world: B independent episodes of N robots and N goals, in torch.

State tensors are [B, N, 2] float64 (positions m, velocities m/s), goals
[B, N, 2], obstacles [B, M, 3]. The world owns its torch.Generator:
`reset(seed=...)` makes the random training scenarios a function of the seed
alone, whatever the global RNG state.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gpg_core.dynamics import Dynamics, integrate
from gpg_core.scenario import Scenario


@dataclass(frozen=True)
class RandomScenarioSpec:
    """How random training scenarios are drawn (lengths in m).

    Starts and goals are drawn on jittered grids whose cells are at least
    `min_separation` apart, so the contract "pairwise >= 0.4 m" holds by
    construction. The cell sizes are drawn per episode from `start_spacing` and
    `goal_spacing` (density: compact blocks of robots, sparser formations of
    goals, as at evaluation), and the goal grid is offset from the start grid by
    a distance drawn from `goal_offset` (goals near and far).

    Attributes:
        start_spacing: (min, max) cell size of the start grid.
        goal_spacing: (min, max) cell size of the goal grid.
        goal_offset: (min, max) distance between start and goal grid centres.
        min_separation: guaranteed pairwise distance of starts and of goals.
        num_obstacles: disks per episode, placed between starts and goals.
        obstacle_radius: (min, max) disk radius.
    """

    start_spacing: tuple[float, float] = (0.45, 1.0)
    goal_spacing: tuple[float, float] = (0.6, 1.4)
    goal_offset: tuple[float, float] = (0.0, 6.0)
    min_separation: float = 0.4
    num_obstacles: int = 0
    obstacle_radius: tuple[float, float] = (0.2, 0.5)


def _uniform(generator, shape, low, high):
    return low + (high - low) * torch.rand(shape, generator=generator, dtype=torch.float64)


def _jittered_grid(generator, batch: int, count: int, spacing: torch.Tensor, min_separation: float) -> torch.Tensor:
    """[B, count, 2] points, centred on 0, on random cells of a grid of cell `spacing` [B]."""
    side = int(np.ceil(np.sqrt(count * 2.0)))  # twice as many cells as points: random shapes
    cells = torch.stack(torch.meshgrid(torch.arange(side), torch.arange(side), indexing="ij"), -1).reshape(-1, 2)
    choice = torch.argsort(torch.rand(batch, side * side, generator=generator), dim=1)[:, :count]
    grid = cells[choice].to(torch.float64)  # B x count x 2
    jitter = (spacing - min_separation).clamp(min=0.0)[:, None, None] / 2
    noise = (torch.rand(batch, count, 2, generator=generator, dtype=torch.float64) * 2 - 1) * jitter
    points = grid * spacing[:, None, None] + noise
    return points - points.mean(dim=1, keepdim=True)


def random_scenarios(generator: torch.Generator, batch: int, num_robots: int, spec: RandomScenarioSpec):
    """Random starts, goals and obstacles: ([B, N, 2], [B, N, 2], [B, M, 3]) float64."""
    start_spacing = _uniform(generator, (batch,), *spec.start_spacing)
    goal_spacing = _uniform(generator, (batch,), *spec.goal_spacing)
    starts = _jittered_grid(generator, batch, num_robots, start_spacing, spec.min_separation)
    goals = _jittered_grid(generator, batch, num_robots, goal_spacing, spec.min_separation)
    angle = _uniform(generator, (batch,), 0.0, 2 * np.pi)
    distance = _uniform(generator, (batch,), *spec.goal_offset)
    offset = torch.stack([angle.cos(), angle.sin()], -1) * distance[:, None]
    goals = goals + offset[:, None, :]
    obstacles = torch.zeros(batch, spec.num_obstacles, 3, dtype=torch.float64)
    if spec.num_obstacles:
        # Disks along the start -> goal line, kept clear of every start and goal.
        along = _uniform(generator, (batch, spec.num_obstacles), 0.3, 0.7)
        side = _uniform(generator, (batch, spec.num_obstacles), -1.5, 1.5)
        normal = torch.stack([-offset[:, 1], offset[:, 0]], -1) / distance.clamp(min=1e-9)[:, None]
        centres = along[..., None] * offset[:, None, :] + side[..., None] * normal[:, None, :]
        radius = _uniform(generator, (batch, spec.num_obstacles), *spec.obstacle_radius)
        points = torch.cat([starts, goals], 1)
        clearance = torch.cdist(centres, points).min(dim=-1).values - 0.1 - spec.min_separation / 2
        radius = torch.minimum(radius, clearance).clamp(min=0.0)
        obstacles = torch.cat([centres, radius[..., None]], -1)
    return starts, goals, obstacles


class World:
    """B episodes of the unlabeled motion-planning problem.

    Args:
        dynamics: model and limits.
        robot_radius, goal_radius: m.
    """

    def __init__(self, dynamics: Dynamics, robot_radius: float = 0.1, goal_radius: float = 0.1):
        self.dynamics = dynamics
        self.robot_radius = robot_radius
        self.goal_radius = goal_radius
        self.generator = torch.Generator()
        self.positions = self.velocities = self.goals = self.obstacles = None
        self.time = 0.0

    def reset(
        self,
        seed: int | None = None,
        batch: int = 1,
        num_robots: int = 5,
        random_spec: RandomScenarioSpec | None = None,
        scenarios: list[Scenario] | None = None,
        repeats: int = 1,
    ) -> None:
        """Start new episodes: from `scenarios` (all of one N) or random ones drawn from the seed.

        With `repeats` r > 1, batch / r random scenarios are drawn and each is
        played r times in a row (episodes b*r ... b*r + r - 1), so a training
        baseline can compare rollouts of the same scenario.
        """
        if seed is not None:
            self.generator.manual_seed(seed)
        if scenarios:
            starts = torch.as_tensor(np.stack([s.starts for s in scenarios]), dtype=torch.float64)
            goals = torch.as_tensor(np.stack([s.goals for s in scenarios]), dtype=torch.float64)
            obstacles = torch.as_tensor(np.stack([s.obstacles for s in scenarios]), dtype=torch.float64)
        else:
            if batch % repeats:
                raise ValueError(f"batch {batch} is not a multiple of repeats {repeats}")
            drawn = random_scenarios(self.generator, batch // repeats, num_robots, random_spec or RandomScenarioSpec())
            starts, goals, obstacles = (x.repeat_interleave(repeats, dim=0) for x in drawn)
        self.positions, self.goals, self.obstacles = starts, goals, obstacles
        self.velocities = torch.zeros_like(starts)
        self.time = 0.0

    @property
    def batch(self) -> int:
        return self.positions.shape[0]

    @property
    def num_robots(self) -> int:
        return self.positions.shape[1]

    def step(self, command: torch.Tensor) -> None:
        """Advance dt with commands [B, N, 2] (velocity or acceleration, see Dynamics)."""
        if command.shape != self.positions.shape:
            raise ValueError(f"got command {tuple(command.shape)}, expected {tuple(self.positions.shape)}")
        self.positions, self.velocities = integrate(self.dynamics, self.positions, self.velocities, command)
        self.time += self.dynamics.dt
