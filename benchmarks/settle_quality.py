"""How much of the time to cover is the settled assignment's: the run from the shipped settle against the same
run from CAPT's assignment and from a local auction.

    .venv/bin/python benchmarks/settle_quality.py [--robots 110] [--goals 100] [--kinds uniform,gaussian]
                                                  [--seed 60] [--seeds 5] [--radius 4] [--policy DIR]

For each dense scene (gpg_core.dense_scenes) this runs gpg-eval's rollout of the
policy three times, changing only what the first step of the goal list settles
to (SwapAssignment.settle, wrapped here); the swaps of the run stay as shipped:

- settle: the shipped settle (swap steps on the unmoved positions);
- CAPT start: CAPT's assignment from the start positions (min summed squared
  distance; rectangular with N != M), the oracle no robot can compute;
- local auction: an epsilon-scaling Jacobi auction (Bertsekas) in which a robot
  bids only for goals within --radius m of it, every price known within that
  radius (a centralised emulation: no messages, no delays). It prints the auction
  rounds, or "infeasible" when some robot (goal, with spares) has nothing within
  the radius, and then runs the shipped settle. With N != M this forward auction
  with epsilon-scaling is not exact (items left over keep their prices;
  Bertsekas' forward-reverse auction is), so it bounds what a local auction
  could do from below, not from above.

Prints time / CAPT per scene and way, and medians. What it measures: whether a
settle nearer CAPT's assignment would close the gap the swaps leave (110 robots /
100 goals, uniform seeds 60-64: shipped 1.00-1.43 x, CAPT start 0.99-1.04 x, local
auction 0.95-1.16 x in 107-183 rounds). The runs are chaotic in the start: the
same scene rounded to the 6 decimals of a scenario file can take 1.16 x where
the unrounded one takes 1.49 x, so read a row as one sample.
"""
from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.assignment.batched import SwapAssignment  # noqa: E402
from gpg_core.capt import capt_assignment  # noqa: E402
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"
EPSILON_END = 0.01  # m^2: the auction's last epsilon (its assignment is within N x this of the optimum)
ROUND_LIMIT = 20000


def auction(cost: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, int] | None:
    """Jacobi epsilon-scaling auction: bidders [A] for items [T] (A <= T), benefit -cost [A, T] (m^2), bids only
    where `allowed`. Returns (item of each bidder, rounds), or None when a bidder has no item allowed or the
    rounds run out. Each round every unassigned bidder bids for its best item, price + (best - second best net
    value) + epsilon; each item goes to its highest bid and its previous holder is unassigned again."""
    if not allowed.any(axis=1).all():
        return None
    bidders, items = cost.shape
    value = np.where(allowed, -cost, -np.inf)
    price = np.zeros(items)
    epsilon, rounds = max(1.0, float(cost[allowed].max()) / 4), 0
    while True:
        holder, item = np.full(items, -1), np.full(bidders, -1)
        while (item < 0).any():
            rounds += 1
            if rounds > ROUND_LIMIT:
                return None
            free = np.flatnonzero(item < 0)
            net = value[free] - price[None]
            order = np.argsort(-net, axis=1)[:, :2]
            best = net[np.arange(len(free)), order[:, 0]]
            second = net[np.arange(len(free)), order[:, 1]] if items > 1 else best - 10 * epsilon
            second = np.where(np.isfinite(second), second, best - 10 * epsilon)
            bid = price[order[:, 0]] + (best - second) + epsilon
            for target in np.unique(order[:, 0]):
                bidding = np.flatnonzero(order[:, 0] == target)
                winner = free[bidding[np.argmax(bid[bidding])]]
                if holder[target] >= 0:
                    item[holder[target]] = -1
                holder[target], item[winner], price[target] = winner, target, bid[bidding].max()
        if epsilon <= EPSILON_END:
            return item, rounds
        epsilon = max(EPSILON_END, epsilon / 4)


def auction_assignment(starts: np.ndarray, goals: np.ndarray, radius: float) -> tuple[np.ndarray, int] | None:
    """([N] goal per robot, -1 none; rounds) of the local auction, or None where it cannot finish. With more
    robots than goals the goals bid for robots (the robots left over are spares)."""
    cost = ((starts[:, None] - goals[None]) ** 2).sum(-1)
    allowed = cost <= radius ** 2
    if len(starts) <= len(goals):
        result = auction(cost, allowed)
        return None if result is None else result
    result = auction(cost.T, allowed.T)
    if result is None:
        return None
    held = np.full(len(starts), -1)
    held[result[0]] = np.arange(len(goals))
    return held, result[1]


@contextlib.contextmanager
def settled_to(assign):
    """SwapAssignment.settle replaced: `assign(positions [N, 2], goals [M, 2])` -> [N] goals held, or None for the
    shipped settle."""
    shipped = SwapAssignment.settle

    def settle(assignment, positions, goals):
        if not assignment.settling:
            return
        held = assign(positions[0], goals[0])
        if held is None:
            return shipped(assignment, positions, goals)
        assignment.settling = False
        assignment.held_against(goals.shape[1])
        assignment.held = np.asarray(held, dtype=np.int64)[None].copy()
        assignment.kept[:] = -1  # every free goal stays free: the start is final up to the run's swaps

    SwapAssignment.settle = settle
    try:
        yield
    finally:
        SwapAssignment.settle = shipped


def time_ratio(policy, scenario) -> float | None:
    metrics = evaluate(policy, scenario, max_time=60.0).metrics
    return metrics["time_ratio"] if metrics["final_coverage"] == 1.0 else None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", type=int, default=110)
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--kinds", default="uniform,gaussian")
    parser.add_argument("--seed", type=int, default=60)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--radius", type=float, default=4.0, help="m: the goals a robot bids for in the auction")
    parser.add_argument("--policy", default=str(POLICY), help="policy folder (default the shipped single integrator)")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if k not in DENSE_KINDS]
    if unknown:
        parser.error(f"unknown kind {unknown[0]!r}, expected some of {','.join(DENSE_KINDS)}")
    policy = load_policy(args.policy)
    rounds: dict[str, int | None] = {}

    def by_auction(starts, goals):
        result = auction_assignment(starts, goals, args.radius)
        rounds["last"] = None if result is None else result[1]
        return None if result is None else result[0]

    ways = {"settle": lambda starts, goals: None, "CAPT start": capt_assignment, "local auction": by_auction}
    results: dict[str, list[float]] = {way: [] for way in ways}
    print(f"| scene | settle | CAPT start | local auction (r = {args.radius:g} m) | auction rounds |")
    print("|---|---|---|---|---|")
    for kind in kinds:
        for seed in range(args.seed, args.seed + args.seeds):
            scenario = dense_scenario(kind, args.robots, seed, goal_count=args.goals)
            row = {}
            for way, assign in ways.items():
                with settled_to(assign):
                    row[way] = time_ratio(policy, scenario)
                results[way].append(row[way] if row[way] is not None else float("inf"))
            shown = {way: "not covered" if ratio is None else f"{ratio:.3f}" for way, ratio in row.items()}
            auction_rounds = "infeasible" if rounds.get("last") is None else str(rounds["last"])
            print(f"| {scenario.name} | {shown['settle']} | {shown['CAPT start']} | {shown['local auction']} | "
                  f"{auction_rounds} |", flush=True)
    for way, ratios in results.items():
        print(f"{way}: median time / CAPT {statistics.median(ratios):.3f}, worst {max(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
