"""Training throughput: robot-steps per second of one batched iteration (rollout + backward + Adam step).

    python benchmarks/training_throughput.py [--episodes 64] [--steps 100] [--repeats 5] [--goal-selection assigned]

Prints, for N = 5 and N = 10, the median over `repeats` iterations, measured
side by side in one run. robot-steps = episodes x N x steps per iteration.
"""
from __future__ import annotations

import argparse
import statistics
import time

import torch

from gpg_core.observation import GOAL_SELECTIONS
from gpg_core.rewards import discounted_returns
from gpg_core.training import TrainConfig, advantages, make_policy, rollout, update_policy
from gpg_core.world import World


def measure(robots: int, episodes: int, steps: int, repeats: int, goal_selection: str) -> tuple[float, float, float]:
    config = TrainConfig(episodes=episodes, episode_steps=steps, algo="baseline", goal_selection=goal_selection)
    controller = config.controller()
    policy = make_policy(config, controller.observation.size)
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    noise = torch.Generator().manual_seed(0)
    world = World(controller.dynamics)
    rates, rollout_times, update_times = [], [], []
    for iteration in range(repeats + 1):
        world.reset(seed=iteration, batch=episodes, num_robots=robots, repeats=config.repeats)
        started = time.perf_counter()
        batch = rollout(policy, controller, world, steps, config.reward_weights(), noise)
        rolled = time.perf_counter()
        update_policy(policy, optimizer, config, batch, advantages(discounted_returns(batch.rewards, config.gamma), config.algo, config.repeats), noise)
        finished = time.perf_counter()
        if iteration:  # the first iteration warms up allocators and imports
            rates.append(episodes * robots * steps / (finished - started))
            rollout_times.append(rolled - started)
            update_times.append(finished - rolled)
    return statistics.median(rates), statistics.median(rollout_times), statistics.median(update_times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--goal-selection", choices=GOAL_SELECTIONS, default="assigned",
                        help="default: the shipped single-integrator policy's")
    args = parser.parse_args()
    print(f"training throughput, {args.episodes} episodes x {args.steps} steps per iteration, goal selection "
          f"{args.goal_selection}, torch threads {torch.get_num_threads()}")
    print("| N | robot-steps/s (median) | rollout s | backward+step s |")
    print("|---|---|---|---|")
    for robots in (5, 10):
        rate, rolled, updated = measure(robots, args.episodes, args.steps, args.repeats, args.goal_selection)
        print(f"| {robots} | {rate:,.0f} | {rolled:.2f} | {updated:.2f} |")


if __name__ == "__main__":
    main()
