"""The shared reward of the seed paper, r = w1 r_G + w2 r_R + w3 r_O, batched in torch.

r_G(t) = -max_j min_i |p_i - g_j|     (m; the worst-covered goal)
r_R(t) = -1 if any pair of robots is closer than 2 r, else 0
r_O(t) = -1 if any robot overlaps an obstacle disk, else 0

Every robot receives the same reward. Two terms beyond the plain variant (both
0 there): `mean_goal` adds -mean_j min_i |p_i - g_j| (a denser goal term) and
`coverage` adds the share of goals with a robot within the goal radius (the
paper's alpha-if-covered reward made gradual). Goals are more than two goal
radii apart, so no robot is within the radius of two goals and that share is
exactly the distinct-robot coverage.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class RewardWeights:
    """w1 (goal, per m), w2 (robot collision), w3 (obstacle collision), mean goal (per m), coverage."""

    goal: float = 1.0
    collision: float = 1.0
    obstacle: float = 1.0
    mean_goal: float = 0.0
    coverage: float = 0.0


def goal_distances(positions: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
    """[B, G] distance from each goal to its nearest robot, m."""
    return torch.cdist(goals, positions).min(dim=-1).values


def any_robot_collision(positions: torch.Tensor, robot_radius: float) -> torch.Tensor:
    """[B] 1.0 where some pair of robots is closer than 2 r."""
    distance = torch.cdist(positions, positions)
    distance = distance + torch.eye(positions.shape[1], dtype=distance.dtype) * 1e9
    return (distance < 2 * robot_radius).flatten(1).any(dim=1).to(positions.dtype)


def any_obstacle_hit(positions: torch.Tensor, obstacles: torch.Tensor, robot_radius: float) -> torch.Tensor:
    """[B] 1.0 where some robot overlaps some obstacle disk."""
    if obstacles.shape[1] == 0:
        return torch.zeros(positions.shape[0], dtype=positions.dtype)
    gap = torch.cdist(positions, obstacles[..., :2]) - obstacles[:, None, :, 2] - robot_radius
    return (gap < 0).flatten(1).any(dim=1).to(positions.dtype)


def shared_reward(
    weights: RewardWeights, positions: torch.Tensor, goals: torch.Tensor, obstacles: torch.Tensor, robot_radius: float,
    goal_radius: float = 0.1,
) -> torch.Tensor:
    """[B] reward of one step."""
    distances = goal_distances(positions, goals)
    reward = -weights.goal * distances.max(dim=-1).values
    if weights.mean_goal:
        reward = reward - weights.mean_goal * distances.mean(dim=-1)
    if weights.coverage:
        reward = reward + weights.coverage * (distances <= goal_radius).to(distances.dtype).mean(dim=-1)
    reward = reward - weights.collision * any_robot_collision(positions, robot_radius)
    if obstacles.shape[1]:
        reward = reward - weights.obstacle * any_obstacle_hit(positions, obstacles, robot_radius)
    return reward


def discounted_returns(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """Reward-to-go G_t = sum_{s >= t} gamma^(s - t) r_s over the first axis: [T, ...] -> [T, ...]."""
    returns = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = running
    return returns
