"""Evaluation time per control step vs N (observation, graph, filter, shield, world step, metrics).

    python benchmarks/eval_step_time.py [--policy policies/single_integrator] [--steps 30]
    python benchmarks/eval_step_time.py --full-1000   # also times a whole 1000-robot, 600-step run

Prints the median seconds per step for N = 10, 30, 100, 300, 1000 on the
ring formation at F2, measured side by side in one run.
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from gpg_core.evaluation import evaluate
from gpg_core.formations import formation_scenario
from gpg_core.policy_folder import load_policy

DEFAULT_POLICY = Path(__file__).resolve().parents[1] / "policies" / "single_integrator"


def seconds_per_step(policy, robots: int, steps: int, repeats: int = 3) -> float:
    scenario = formation_scenario("ring", robots, "F2")
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run = evaluate(policy, scenario, max_time=steps * policy.config.dynamics.dt, hold_time=1e9)
        times.append((time.perf_counter() - started) / run.metrics["steps"])
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default=str(DEFAULT_POLICY))
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--full-1000", action="store_true")
    args = parser.parse_args()
    policy = load_policy(args.policy)
    print(f"evaluation time per step, policy {args.policy}, shield on, median of 3 runs of {args.steps} steps")
    print("| N | ms per step | robot-steps/s |")
    print("|---|---|---|")
    for robots in (10, 30, 100, 300, 1000):
        seconds = seconds_per_step(policy, robots, args.steps)
        print(f"| {robots} | {1000 * seconds:.1f} | {robots / seconds:,.0f} |")
    if args.full_1000:
        scenario = formation_scenario("ring", 1000, "F2")
        started = time.perf_counter()
        run = evaluate(policy, scenario, max_time=60.0, hold_time=1e9)
        print(f"1000 robots, {run.metrics['steps']} steps: {time.perf_counter() - started:.1f} s wall, "
              f"coverage {run.metrics['final_coverage']:.3f}, collisions {run.metrics['collisions']}")


if __name__ == "__main__":
    main()
