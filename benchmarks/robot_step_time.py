"""CPU time of one robot's controller step (what each robot_agent computes per step), without ROS.

    .venv/bin/python benchmarks/robot_step_time.py [--policy DIR] [--robots 100] [--sim-time 3] [--repeats 3]

Runs gpg-eval's per-robot path (every robot its own RobotController, the messages
passed between them: gpg_core.faults.PerRobotControl) on the ring formation at
F2 and times each step's commands of all robots in CPU seconds (time.process_time,
so other processes on this noisy machine count less than in wall time). A robot's
step = a step's time / N. Printed: the median over the steps after the first (the
first holds the settle rounds) of the fastest of --repeats runs, and each run's
median. Differences under about 15 % are within this machine's noise from one
process to the next: compare two versions by alternating runs of both.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gpg_core.faults as faults  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402


def step_times(policy, scenario, sim_time: float) -> list[float]:
    """CPU s of each step's commands of all robots, over one per-robot rollout."""
    times = []
    commands = faults.PerRobotControl.commands

    def timed(self, *args, **kwargs):
        started = time.process_time()
        result = commands(self, *args, **kwargs)
        times.append(time.process_time() - started)
        return result

    faults.PerRobotControl.commands = timed
    try:
        evaluate(policy, scenario, max_time=sim_time, per_robot=True)
    finally:
        faults.PerRobotControl.commands = commands
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator_delayed"))
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--sim-time", type=float, default=3.0, help="simulated s per run (default 3)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    policy = load_policy(args.policy)
    scenario = formation_scenario("ring", args.robots, "F2")
    runs = []
    for repeat in range(args.repeats):
        runs.append(step_times(policy, scenario, args.sim_time)[1:])
        print(f"  run {repeat + 1}/{args.repeats}: {1e3 * np.median(runs[-1]) / args.robots:.3f} ms", file=sys.stderr,
              flush=True)
    fastest = np.min(np.array(runs), axis=0)
    print(f"one robot's controller step, {args.robots}-robot ring at F2, policy {args.policy}: "
          f"{1e3 * np.median(fastest) / args.robots:.3f} ms CPU (median over steps of the fastest of "
          f"{args.repeats} runs; runs' medians {', '.join(f'{1e3 * np.median(r) / args.robots:.3f}' for r in runs)})")


if __name__ == "__main__":
    main()
