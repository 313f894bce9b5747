"""How fast the decentralised swap assignment converges, and what a step of it costs.

    .venv/bin/python benchmarks/assignment_convergence.py [--robots 100,300,1000] [--seed 0] [--policy DIR]

For each N and dense scene kind (gpg_core.dense_scenes: robots start among or
beside their goals, robot n holding goal n of a list in random order; "start
groups": how many groups out of each other's range they start in,
gpg_core.assignment.groups) this runs
`gpg-eval`'s rollout of the shipped single-integrator policy and watches the
assignment (SwapAssignment.settle and .step, wrapped here): the settle steps
before anyone moves (gpg_core.assignment.settle: until a step swaps no pair, at
most W), the auction's rounds until its last robot stopped (gpg_core.assignment.auction;
"-": not run, more than 150 goals; "ran out": a group never stopped and kept the swaps' goals) and their
wall time together, the control step of the last swap (after it no pair
of swap candidates would trade), the summed squared distance robot-to-held-goal
at the start (robot n: goal n), after settling and after the last swap against
CAPT's from the same positions, the time to cover every goal against CAPT's
makespan, and the wall time of the assignment per robot-step (swap candidates,
proposals, swaps; median over the run's steps). Prints one table; medians per N
at the end.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.capt import capt_assignment  # noqa: E402
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.assignment.batched import SwapAssignment  # noqa: E402
from gpg_core.assignment.groups import start_groups  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"


class AssignmentWatch:
    """Wraps SwapAssignment.settle and .step: the settle steps and their wall time, and per control step the
    swaps made, the positions and goals held, the wall time."""

    def __init__(self):
        self.original_step, self.original_settle = SwapAssignment.step, SwapAssignment.settle
        self.steps: list[dict] = []
        self.settle: dict = {}

    def __enter__(self):
        watch = self

        def settle(assignment, positions, goals):
            first = assignment.settling
            before = assignment.held_against(goals.shape[1])[0].copy()
            started = time.perf_counter()
            watch.original_settle(assignment, positions, goals)
            if first:
                watch.settle = {"steps": int(assignment.settled_after[0]), "seconds": time.perf_counter() - started,
                                "auction_rounds": int(assignment.auction_rounds[0]),
                                "start": {"positions": positions[0].copy(), "goals": goals[0], "held": before},
                                "settled": {"positions": positions[0].copy(), "goals": goals[0],
                                            "held": assignment.held[0].copy()}}

        def step(assignment, positions, goals, shift):
            before = assignment.held_against(goals.shape[1]).copy()
            started = time.perf_counter()
            watch.original_step(assignment, positions, goals, shift)
            elapsed = time.perf_counter() - started
            watch.steps.append({"swaps": int((assignment.held != before).sum()) // 2, "seconds": elapsed,
                                "positions": positions[0].copy(), "goals": goals[0],
                                "held": assignment.held[0].copy()})

        SwapAssignment.step, SwapAssignment.settle = step, settle
        return self

    def __exit__(self, *exc):
        SwapAssignment.step, SwapAssignment.settle = self.original_step, self.original_settle


def cost_against_capt(step: dict) -> float:
    """sum_n |x_n - g_held(n)|^2 of a step's assignment over that of CAPT's from the same positions."""
    positions, goals, held = step["positions"], step["goals"], step["held"]
    optimal = capt_assignment(positions, goals)
    mine = ((positions[held < len(goals)] - goals[held[held < len(goals)]]) ** 2).sum()
    best = ((positions[optimal >= 0] - goals[optimal[optimal >= 0]]) ** 2).sum()
    return float(mine / max(best, 1e-12))


def measure(policy, kind: str, robots: int, seed: int) -> dict:
    scenario = dense_scenario(kind, robots, seed)
    with AssignmentWatch() as watch:
        run = evaluate(policy, scenario, max_time=120.0)
    steps = watch.steps
    last_swap = max((k for k, s in enumerate(steps) if s["swaps"]), default=-1)
    settled = steps[min(last_swap + 1, len(steps) - 1)]
    settle = watch.settle
    return {"kind": kind, "robots": robots, "groups": len(start_groups(policy.config, scenario.starts)),
            "settle_steps": settle["steps"], "settle_s": settle["seconds"],
            "auction_rounds": settle["auction_rounds"],
            "last_swap_step": last_swap + 1, "swaps": sum(s["swaps"] for s in steps),
            "start_cost": cost_against_capt(settle["start"]), "after_settle_cost": cost_against_capt(settle["settled"]),
            "settled_cost": cost_against_capt(settled),
            "time_ratio": run.metrics["time_ratio"], "coverage": run.metrics["final_coverage"],
            "collisions": run.metrics["collisions"],
            "us_per_robot_step": statistics.median(s["seconds"] for s in steps) / robots * 1e6}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", default="100,300,1000", help="comma list of N")
    p.add_argument("--kinds", default=",".join(DENSE_KINDS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--policy", default=str(POLICY), help="policy folder (default the shipped single integrator)")
    args = p.parse_args()
    policy = load_policy(args.policy)
    print("| N | scene | start groups | settle steps | auction rounds | settle wall s | control steps to the last swap | "
          "swaps while moving | cost / CAPT at start | after settling | at the last swap | time / CAPT | coverage | "
          "collisions | assignment us / robot-step |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for robots in [int(n) for n in args.robots.split(",") if n]:
        for kind in [k for k in args.kinds.split(",") if k]:
            row = measure(policy, kind, robots, args.seed)
            rows.append(row)
            ratio = "-" if row["time_ratio"] is None else f"{row['time_ratio']:.3f}"
            auction = ("-" if row["auction_rounds"] == 0 else f"{row['auction_rounds']} (ran out)"
                       if row["auction_rounds"] >= policy.config.auction_rounds else str(row["auction_rounds"]))
            print(f"| {robots} | {kind} | {row['groups']} | {row['settle_steps']} | {auction} | {row['settle_s']:.2f} | {row['last_swap_step']} | "
                  f"{row['swaps']} | {row['start_cost']:.2f} | {row['after_settle_cost']:.3f} | "
                  f"{row['settled_cost']:.3f} | {ratio} | {row['coverage']:.3f} | {row['collisions']} | "
                  f"{row['us_per_robot_step']:.1f} |", flush=True)
    for robots in sorted({r["robots"] for r in rows}):
        mine = [r for r in rows if r["robots"] == robots]
        ratios = [r["time_ratio"] if r["time_ratio"] is not None else float("inf") for r in mine]
        print(f"N = {robots}: median settle steps {statistics.median(r['settle_steps'] for r in mine)}, "
              f"median control steps to the last swap {statistics.median(r['last_swap_step'] for r in mine)}, "
              f"median time / CAPT {statistics.median(ratios):.3f}, "
              f"median {statistics.median(r['us_per_robot_step'] for r in mine):.1f} us per robot-step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
