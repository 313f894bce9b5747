"""How fast the assignment protocol goes quiet, and what its rounds cost, against N.

    .venv/bin/python benchmarks/assignment_convergence.py [--robots 100,300,1000] [--kinds ...] [--seed 0]
        [--policy DIR] [--loss P]

For each N and dense scene kind (gpg_core.dense_scenes: robots start among or
beside their goals, listed in random order) the robots stand at their starts
and run the protocol of the policy (gpg_core.assignment.batched.Assignment,
gpg-eval's form, every round charged `round_time_s`) until it is quiet: every
robot has planned and its table has stood quiet for quiet_rounds rounds. It
prints, per scene, the start groups (connected components of the start graph,
gpg_core.assignment.groups), the rounds and seconds until every robot first
planned, until quiet, and until the last change of any robot's goal (the run
goes on for 1 s of rounds after quiet to see one), the tables left (one per
group once the flood is done), the summed squared distance of the goals held
against CAPT's from the same positions (1.000: CAPT's own; groups apart may
stand above it), the messages' mean entries, and the wall time of a round per
robot. Medians per N at the end. `--loss P` drops each message with
probability P (seed --seed).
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

from gpg_core.assignment.batched import Assignment  # noqa: E402
from gpg_core.assignment.groups import start_groups  # noqa: E402
from gpg_core.capt import capt_assignment  # noqa: E402
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"
LIMIT_S = 60.0  # s of rounds after which a scene is reported as not quiet
AFTER_QUIET_S = 1.0  # s of rounds run on after quiet, to see a late change


def cost_against_capt(positions: np.ndarray, goals: np.ndarray, held: np.ndarray) -> float:
    """sum_n |x_n - g_held(n)|^2 over CAPT's from the same positions (robots holding no goal count 0)."""
    optimal = capt_assignment(positions, goals)
    mine = ((positions[held >= 0] - goals[held[held >= 0]]) ** 2).sum()
    best = ((positions[optimal >= 0] - goals[optimal[optimal >= 0]]) ** 2).sum()
    return float(mine / max(best, 1e-12))


def measure(policy, kind: str, robots: int, seed: int, loss: float) -> dict:
    scenario = dense_scenario(kind, robots, seed)
    config = policy.config
    spec = config.assignment
    positions, goals = scenario.starts[None], scenario.goals[None]
    assignment = Assignment(config, 1, robots)
    rng = np.random.default_rng(seed)
    delivery = None if loss <= 0 else (lambda follows: follows & (rng.random(follows.shape) >= loss))
    first_planned = quiet_at = last_change = None
    held = assignment.held(positions, goals)[0].copy()
    entries, messages, wall = 0, 0, 0.0
    while True:
        started = time.perf_counter()
        assignment.rounds(positions, goals, delivery)
        wall += time.perf_counter() - started
        now_rounds = assignment.round_index
        sent = assignment.outbox.sent[0]
        entries += int((assignment.outbox.slot_id[0][sent] >= 0).sum())  # (the last round of each step)
        messages += int(sent.sum())
        state = assignment.state
        new_held = assignment.held(positions, goals)[0]
        if not np.array_equal(new_held, held):
            last_change, held = now_rounds, new_held.copy()
        if first_planned is None and state.planned.all():
            first_planned = now_rounds
        if quiet_at is None and state.planned.all() and (state.quiet >= spec.quiet_rounds).all():
            quiet_at = now_rounds
        seconds = now_rounds * spec.round_time_s
        if (quiet_at is not None and seconds >= quiet_at * spec.round_time_s + AFTER_QUIET_S) or seconds >= LIMIT_S:
            break
    report = assignment.report()
    return {"kind": kind, "robots": robots, "groups": len(start_groups(config, scenario.starts)),
            "first_planned": first_planned, "quiet": quiet_at, "last_change": last_change or 0,
            "tables": report["tables"], "cost": cost_against_capt(scenario.starts, scenario.goals, held),
            "entries": entries / max(messages, 1), "us_per_robot_round": wall / assignment.round_index / robots * 1e6,
            "round_time_s": spec.round_time_s}


def fmt(rounds: int | None, round_time_s: float) -> str:
    return "not quiet" if rounds is None else f"{rounds} ({rounds * round_time_s:.2f} s)"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", default="100,300,1000", help="comma list of N")
    p.add_argument("--kinds", default=",".join(DENSE_KINDS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--loss", type=float, default=0.0, help="probability that a message is lost")
    p.add_argument("--policy", default=str(POLICY), help="policy folder (default the shipped single integrator)")
    args = p.parse_args()
    policy = load_policy(args.policy)
    print(f"protocol: {policy.config.assignment.to_dict()}, loss {args.loss}")
    print("| N | scene | start groups | rounds (s) to every robot planned | to quiet | to the last goal change | "
          "tables | cost / CAPT | entries / message | us / robot-round |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for robots in [int(n) for n in args.robots.split(",") if n]:
        for kind in [k for k in args.kinds.split(",") if k]:
            row = measure(policy, kind, robots, args.seed, args.loss)
            rows.append(row)
            rt = row["round_time_s"]
            print(f"| {robots} | {kind} | {row['groups']} | {fmt(row['first_planned'], rt)} | {fmt(row['quiet'], rt)} | "
                  f"{fmt(row['last_change'], rt)} | {row['tables']} | {row['cost']:.3f} | {row['entries']:.1f} | "
                  f"{row['us_per_robot_round']:.1f} |", flush=True)
    for robots in sorted({r["robots"] for r in rows}):
        mine = [r for r in rows if r["robots"] == robots]
        quiet = [r["quiet"] if r["quiet"] is not None else float("inf") for r in mine]
        rt = mine[0]["round_time_s"]
        print(f"N = {robots}: median rounds to quiet {statistics.median(quiet):g} "
              f"({statistics.median(quiet) * rt:.2f} s), max {max(quiet):g}; median cost / CAPT "
              f"{statistics.median(r['cost'] for r in mine):.3f}; median "
              f"{statistics.median(r['us_per_robot_round'] for r in mine):.1f} us per robot-round")
    return 0


if __name__ == "__main__":
    sys.exit(main())
