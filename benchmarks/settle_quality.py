"""How much of the time to cover is the settled assignment's: the run from the settle's swaps alone, from the
swaps and the auction (as shipped), and from CAPT's assignment.

    .venv/bin/python benchmarks/settle_quality.py [--robots 110] [--goals 100] [--kinds uniform,gaussian]
                                                  [--seed 60] [--seeds 5] [--policy DIR]

For each dense scene (gpg_core.dense_scenes) this runs gpg-eval's rollout of the
policy three times, changing only what the first step of the goal list settles
to; the swaps of the run stay as shipped:

- swaps: the settle's swap steps alone (auction_rounds 0);
- swaps + auction: the settle as shipped, the swaps then the auction
  (gpg_core.assignment.auction), with the rounds until its last robot stopped
  ("not stopped": it ran out of rounds and the swaps' goals stand);
- CAPT start: CAPT's assignment from the start positions (min summed squared
  distance; rectangular with N != M), the oracle no robot can compute.

Prints time / CAPT per scene and way, and medians. Seen here (the previous
single-integrator weights, 2026-12-15): 110 robots / 100 goals, uniform seeds
60-64, swaps 1.36 / 1.00 / 1.15 / 1.43 / 1.42 x CAPT, with the auction 1.19 /
1.05 / 0.99 / 1.23 / 1.09, from CAPT's start 1.02 / 1.00 / 0.99 / 1.04 / 1.00.
Clusters stay as they were: their four start clusters do not hear each other
and the auction of each ran out of rounds. The runs are chaotic in the start:
the same scene rounded to the 6 decimals of a scenario file took 1.16 x where
the unrounded one took 1.49 x (the swaps alone), so read a row as one sample.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.assignment.auction import AUCTION_ROUNDS  # noqa: E402
from gpg_core.assignment.batched import SwapAssignment  # noqa: E402
from gpg_core.capt import capt_assignment  # noqa: E402
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.policy_folder import Policy, load_policy  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"


@contextlib.contextmanager
def settled_to(assign):
    """SwapAssignment.settle replaced by `assign(positions [N, 2], goals [M, 2])` -> [N] goals held (None: the
    policy's own settle)."""
    shipped = SwapAssignment.settle
    if assign is None:
        yield
        return

    def settle(assignment, positions, goals):
        if not assignment.settling:
            return
        held = assign(positions[0], goals[0])
        assignment.settling = False
        assignment.held_against(goals.shape[1])
        assignment.held = np.asarray(held, dtype=np.int64)[None].copy()
        assignment.kept[:] = -1  # every free goal stays free: the start is final up to the run's swaps

    SwapAssignment.settle = settle
    try:
        yield
    finally:
        SwapAssignment.settle = shipped


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", type=int, default=110)
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--kinds", default="uniform,gaussian")
    parser.add_argument("--seed", type=int, default=60)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--policy", default=str(POLICY), help="policy folder (default the shipped single integrator)")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if k not in DENSE_KINDS]
    if unknown:
        parser.error(f"unknown kind {unknown[0]!r}, expected some of {','.join(DENSE_KINDS)}")
    shipped = load_policy(args.policy)
    auctioned = Policy(dataclasses.replace(shipped.config, auction_rounds=shipped.config.auction_rounds or AUCTION_ROUNDS),
                       shipped.weights, shipped.training)
    swaps_only = Policy(dataclasses.replace(shipped.config, auction_rounds=0), shipped.weights, shipped.training)
    ways = {"swaps": (swaps_only, None), "swaps + auction": (auctioned, None), "CAPT start": (swaps_only, capt_assignment)}
    results: dict[str, list[float]] = {way: [] for way in ways}
    print("| scene | swaps | swaps + auction | auction rounds | CAPT start |")
    print("|---|---|---|---|---|")
    for kind in kinds:
        for seed in range(args.seed, args.seed + args.seeds):
            scenario = dense_scenario(kind, args.robots, seed, goal_count=args.goals)
            row, rounds = {}, None
            for way, (policy, assign) in ways.items():
                with settled_to(assign):
                    run = evaluate(policy, scenario, max_time=60.0)
                metrics = run.metrics
                row[way] = metrics["time_ratio"] if metrics["final_coverage"] == 1.0 else None
                results[way].append(row[way] if row[way] is not None else float("inf"))
                if way == "swaps + auction":
                    rounds = metrics.get("auction_rounds")
            shown = {way: "not covered" if ratio is None else f"{ratio:.3f}" for way, ratio in row.items()}
            stopped = "not stopped" if rounds is None or rounds >= auctioned.config.auction_rounds else str(rounds)
            print(f"| {scenario.name} | {shown['swaps']} | {shown['swaps + auction']} | {stopped} | "
                  f"{shown['CAPT start']} |", flush=True)
    for way, ratios in results.items():
        print(f"{way}: median time / CAPT {statistics.median(ratios):.3f}, worst {max(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
