"""Robots that stop, in gpg-eval: 110 robots for 100 goals, ten goal holders stopped at a third of CAPT's makespan.

    .venv/bin/python benchmarks/robot_loss.py [--seeds 2] [--max-time 60] [--policy policies/single_integrator]

Scenes: the F2 grid formation (scenarios/n110x100) and dense scenes made here as
`gpg-scenarios --robots 110 --goals 100 --dense uniform,gaussian --seed 1 --seeds S`
would write them (S = --seeds). Robots 3, 13, ..., 93 (each holding a goal at the start) stop
acting and sending at T = CAPT makespan / 3, as `gpg-eval --kill 3:T --kill 13:T ...`
does (every robot on its own RobotController, gpg_core.faults). Prints coverage,
time / CAPT (of the best 100 robots) and collisions per scene, and a bound no assignment could
beat: (T + d / v_max) / CAPT, d the longest distance of the bottleneck matching of the live robots,
where they stood at T, to the goals (the stops known at once, no detection, no chain of swaps).

A robot may stop so near a goal that no other can cover it without touching it
(gpg_core.metrics.blocked_goals): such goals are listed, and the time and the
bound are then also given for the goals left (a time no controller could beat
otherwise is "not all covered").
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from scipy.sparse import csr_matrix  # noqa: E402
from scipy.sparse.csgraph import maximum_bipartite_matching  # noqa: E402

from gpg_core.capt import capt_plan  # noqa: E402
from gpg_core.dense_scenes import dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.faults import EvalFaults  # noqa: E402
from gpg_core.metrics import coverage  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402
from gpg_core.scenario import load_scenario  # noqa: E402

STOPPED = tuple(range(3, 100, 10))


def scenes(seeds: int):
    yield load_scenario(ROOT / "scenarios" / "n110x100" / "F2-grid-110x100.json")
    for kind in ("uniform", "gaussian"):
        for seed in range(1, seeds + 1):
            yield dense_scenario(kind, 110, seed=seed, goal_count=100)


def bottleneck_distance(robots: np.ndarray, goals: np.ndarray) -> float:
    """m: the least d such that robots [R, 2] can be matched to every goal of goals [M, 2] (M <= R) with no
    robot farther than d from its goal (binary search over the R x M distances, a bipartite matching each)."""
    distance = np.linalg.norm(robots[:, None] - goals[None], axis=-1)
    values = np.unique(distance)
    low, high = 0, len(values) - 1
    while low < high:
        middle = (low + high) // 2
        within = csr_matrix(distance.T <= values[middle])  # goals x robots
        if (maximum_bipartite_matching(within, perm_type="column") >= 0).all():
            high = middle
        else:
            low = middle + 1
    return float(values[low])


def bound_ratio(at: float, live: np.ndarray, goals: np.ndarray, v_max: float, makespan: float) -> float:
    """(at + d / v_max) / makespan: the bound of the module docstring, live robots [R, 2] where they stood at the
    stop (s), d their bottleneck distance to goals [M, 2] (m)."""
    return (at + bottleneck_distance(live, goals) / v_max) / makespan


def covered_since(run, goals: np.ndarray, goal_radius: float) -> float | None:
    """s: the first time from which goals [M, 2] (m) stay covered to the end of `run` (None: not covered at the
    end)."""
    covered = np.array([coverage(positions, goals, goal_radius) >= 1.0 for positions in run.positions])
    if not covered[-1]:
        return None
    uncovered = np.flatnonzero(~covered)
    return float(run.t[uncovered[-1] + 1]) if len(uncovered) else 0.0


def ratio_text(seconds: float | None, makespan: float) -> str:
    return "not all covered" if seconds is None else f"{seconds / makespan:.3f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--max-time", type=float, default=60.0, help="simulated s per scene")
    parser.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"), help="policy folder")
    parser.add_argument("--seeds", type=int, default=2, help="dense scenes of seeds 1..S of each kind (default 2)")
    args = parser.parse_args()
    if args.seeds < 0:
        parser.error("--seeds must be 0 or more")
    policy = load_policy(args.policy)
    v_max = policy.config.dynamics.v_max
    print("| scene | stopped at [s] | coverage | time / CAPT | bound | collisions | blocked goals "
          "| the others: time / CAPT | bound |")
    print("|---|---|---|---|---|---|---|---|---|")
    for scenario in scenes(args.seeds):
        makespan = capt_plan(scenario.starts, scenario.goals, v_max, scenario.robot_radius).makespan
        at = round(makespan / 3, 1)
        run = evaluate(policy, scenario, max_time=args.max_time, faults=EvalFaults(kills={r: at for r in STOPPED}))
        m = run.metrics
        at_stop = run.positions[int(np.searchsorted(run.t, at - 1e-9))]
        live = np.array([n for n in range(scenario.num_robots) if n not in STOPPED])
        blocked = m["blocked_goals"]
        row = [scenario.name, f"{at}", f"{m['final_coverage']:.3f}", ratio_text(m["time_to_cover_all_s"], makespan),
               f"{bound_ratio(at, at_stop[live], scenario.goals, v_max, makespan):.3f}", f"{m['collisions']}",
               ", ".join(str(g) for g in blocked) or "none"]
        if blocked:
            others = np.delete(scenario.goals, blocked, axis=0)
            row += [ratio_text(covered_since(run, others, scenario.goal_radius), makespan),
                    f"{bound_ratio(at, at_stop[live], others, v_max, makespan):.3f}"]
        else:
            row += ["", ""]
        print("| " + " | ".join(row) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
