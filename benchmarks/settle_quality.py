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
- local auction: an auction spread over messages (`message_auction`): each
  robot bids only for goals within its reach (--radius m, growing 0.5 m each
  time it is outbid, at most 12 m), prices and owners pass between swap
  candidates one hop a round (max-consensus), each raise at least epsilon,
  which falls from 3.2 m^2 4-fold every --phase-rounds rounds to --epsilon; with spares, robots stand by rather than bid beyond their reach. It
  prints the rounds until nothing changes, or "unsettled" when it does not
  settle in 20,000 rounds or leaves a goal without a robot, and then runs the
  shipped settle. A centralised emulation of what robots would compute (every
  message arrives), not a runtime.

Prints time / CAPT per scene and way, and medians. What it measures: whether a
settle nearer CAPT's assignment would close the gap the swaps leave. Seen here:
from CAPT's start every scene below took 0.97-1.03 x (110 robots / 100 goals,
uniform and gaussian seeds 60-64; 100 / 100 uniform, gaussian, clusters seeds
60-64; 100 / 120 seeds 50-52), against 0.97-1.98 x from the shipped settle. The
message auction (reach from 4 m, epsilon-scaling in phases of 100 rounds) took 100 /
100 uniform seeds 60-64 to 0.99-1.01 x in 349-433 rounds (1082-3683 without the
phases), 110 / 100 uniform to 0.98-1.16 x in 3380-4706 rounds (with spares the
forward auction is slow: they stand by only once prices pass their reach), and
settled 2 of 5 gaussian scenes (0.99-1.00 x); with a fixed 4 m reach it fell into
price wars among goals with too few robots within reach. The runs are chaotic
in the start: the same scene rounded to the 6 decimals of a scenario file took
1.16 x where the unrounded one took 1.49 x, so read a row as one sample.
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
ROUND_LIMIT = 20000
REACH_GROWTH = 0.5  # m a robot's market reach grows each time it is outbid
REACH_LIMIT = 12.0  # m, the most it reaches
EPSILON_START = 3.2  # m^2: the first phase's least raise (epsilon-scaling)
PHASE_ROUNDS = 100  # rounds per phase of epsilon-scaling: uniform N = 100, 329-433 rounds in all (50: 179-534; none: 1082-3683)


def message_auction(starts: np.ndarray, goals: np.ndarray, neighbours: list[list[int]], radius: float,
                    relay: float, epsilon: float, growth: float = REACH_GROWTH,
                    phase_rounds: int = PHASE_ROUNDS) -> tuple[np.ndarray, int] | None:
    """An auction spread over messages, robot by robot: ([N] goal per robot, -1 none; rounds until nothing
    changes), or None when it does not settle within ROUND_LIMIT rounds.

    Every robot tracks (price, owner) of the goals within REACH_LIMIT + `relay` m of it and bids only for those
    within its reach (its market): `radius` m at first, `growth` m more each time it is outbid, at most
    REACH_LIMIT (a fixed reach fell into price wars among goals with too few robots within it). Each round: every robot takes, goal by goal, the highest (price, owner) of
    itself and its `neighbours` [N][...] (max-consensus, one hop a round); one whose goal now has another owner
    is unassigned; every unassigned robot bids for its best goal, value -|x - g|^2 - price, raising that price by
    (best - second best value) + `epsilon` (m^2) and naming itself the owner. With more robots than goals a
    robot stands by (a spare) rather than bid once its best value is below -reach^2, so the robots left over
    stop. Epsilon-scaling: the raise starts at EPSILON_START and falls 4-fold every `phase_rounds` rounds (agreed
    round numbers) down to `epsilon`; at each such round every robot drops its goal and keeps the prices (0:
    `epsilon` throughout)."""
    num_robots, num_goals = len(starts), len(goals)
    cost = ((starts[:, None] - goals[None]) ** 2).sum(-1)
    tracks = cost <= (REACH_LIMIT + relay) ** 2
    reach = np.full(num_robots, float(radius))
    price = np.zeros((num_robots, num_goals))
    owner = np.full((num_robots, num_goals), -1)
    held = np.full(num_robots, -1)
    standing_by = np.zeros(num_robots, dtype=bool)
    width = max(1, max(len(j) for j in neighbours))
    heard = np.array([[n] + list(j) + [n] * (width - len(j)) for n, j in enumerate(neighbours)])  # [N, 1 + D]
    raise_, phase_end = (max(epsilon, EPSILON_START), phase_rounds) if phase_rounds > 0 else (epsilon, 0)
    for rounds in range(1, ROUND_LIMIT + 1):
        if rounds == phase_end and raise_ > epsilon:
            raise_, phase_end = max(epsilon, raise_ / 4), phase_end + phase_rounds
            held, owner, standing_by = np.full(num_robots, -1), np.full((num_robots, num_goals), -1), standing_by & False
        their_price = np.where(tracks[heard], price[heard], -np.inf)  # [N, 1 + D, M]
        best = their_price.max(1)
        their_owner = np.where(their_price == best[:, None], owner[heard], -1)
        new_price = np.where(tracks, best, 0.0)
        new_owner = np.where(tracks, their_owner.max(1), -1)
        rows = np.arange(num_robots)
        outbid = (held >= 0) & (new_owner[rows, np.maximum(held, 0)] != rows)
        reach = np.where(outbid, np.minimum(REACH_LIMIT, reach + growth), reach)
        market = cost <= reach[:, None] ** 2
        new_held = np.where(outbid, -1, held)
        standing_by &= ~outbid
        free = np.flatnonzero((new_held < 0) & ~standing_by & market.any(1))
        if len(free):
            value = np.where(market[free], -cost[free] - new_price[free], -np.inf)
            order = np.argsort(-value, axis=1)[:, :2]
            first = value[np.arange(len(free)), order[:, 0]]
            second = value[np.arange(len(free)), order[:, 1]] if num_goals > 1 else first - radius ** 2
            second = np.where(np.isfinite(second), second, first - radius ** 2)
            gives_up = (first < -(reach[free] ** 2)) & (num_robots > num_goals)  # only spares stand by
            standing_by[free[gives_up]] = True
            bidding, target = free[~gives_up], order[~gives_up, 0]
            new_price[bidding, target] += (first - second)[~gives_up] + raise_
            new_owner[bidding, target] = bidding
            new_held[bidding] = target
        changed = not (np.array_equal(new_price, price) and np.array_equal(new_owner, owner)
                       and np.array_equal(new_held, held))
        price, owner, held = new_price, new_owner, new_held
        if not changed and raise_ <= epsilon:
            return held, rounds
    return None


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
    parser.add_argument("--epsilon", type=float, default=0.05, help="m^2: the auction's last least raise of a price")
    parser.add_argument("--phase-rounds", type=int, default=PHASE_ROUNDS,
                        help="rounds per phase of epsilon-scaling (0: none)")
    parser.add_argument("--policy", default=str(POLICY), help="policy folder (default the shipped single integrator)")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if k not in DENSE_KINDS]
    if unknown:
        parser.error(f"unknown kind {unknown[0]!r}, expected some of {','.join(DENSE_KINDS)}")
    policy = load_policy(args.policy)
    rounds: dict[str, int | None] = {}

    def by_auction(starts, goals):
        graph = policy.config.swap_graph(starts[None])
        listed = [set(int(j) for j in graph.index[0, n][graph.weight[0, n] > 0]) for n in range(len(starts))]
        neighbours = [sorted(listed[n] | {j for j in range(len(starts)) if n in listed[j]}) for n in range(len(starts))]
        result = message_auction(starts, goals, neighbours, args.radius, policy.config.comm_radius, args.epsilon,
                                 phase_rounds=args.phase_rounds)
        rounds["last"] = None if result is None else result[1]
        if result is None or len(set(g for g in result[0] if g >= 0)) < min(len(starts), len(goals)):
            rounds["last"] = None
            return None
        return result[0]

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
            auction_rounds = "unsettled" if rounds.get("last") is None else str(rounds["last"])
            print(f"| {scenario.name} | {shown['settle']} | {shown['CAPT start']} | {shown['local auction']} | "
                  f"{auction_rounds} |", flush=True)
    for way, ratios in results.items():
        print(f"{way}: median time / CAPT {statistics.median(ratios):.3f}, worst {max(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
