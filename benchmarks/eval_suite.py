"""gpg-eval over a suite, every assignment round charged, against CAPT and the decentralised bound.

    .venv/bin/python benchmarks/eval_suite.py --scenarios 'scenarios/dense_n100/*.json' [--max-time 60]
        [--loss P --seed S] [--policy DIR]

Runs gpg_core.evaluation.evaluate (what gpg-eval runs; with --loss, every robot
on its own controller and each message lost with probability P, as
`gpg-eval --loss P --seed S`) on each scenario file and prints coverage, time
to cover against CAPT's makespan, collisions, robots that stalled
(gpg_core.metrics.StallWatch), the start groups (gpg_core.assignment.groups)
and, where there are several, the time against the decentralised bound, and
the wall time; then the median and the largest time / CAPT.
"""
from __future__ import annotations

import argparse
import glob
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.assignment.groups import against_decentralised_bound  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.faults import EvalFaults  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402
from gpg_core.scenario import load_scenario  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenarios", default="scenarios/dense_n100/*.json", help="glob of scenario files")
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"))
    p.add_argument("--max-time", type=float, default=60.0, help="simulated s per scenario")
    p.add_argument("--loss", type=float, default=0.0, help="probability that a message is lost")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    pattern = args.scenarios if Path(args.scenarios).is_absolute() else str(ROOT / args.scenarios)
    files = sorted(glob.glob(pattern))
    if not files:
        print(f"no scenario files match {args.scenarios}", file=sys.stderr)
        return 2
    policy = load_policy(args.policy)
    config = policy.config
    faults = EvalFaults(args.loss, seed=args.seed) if args.loss > 0 else None
    print(f"policy {Path(args.policy).name}, protocol {config.assignment.to_dict()}, loss {args.loss:g}")
    print("| scene | coverage | time / CAPT | collisions | stalled | start groups | / decentralised bound | wall |")
    print("|---|---|---|---|---|---|---|---|")
    ratios = []
    for file in files:
        scenario = load_scenario(file)
        started = time.monotonic()
        metrics = evaluate(policy, scenario, max_time=args.max_time, faults=faults).metrics
        groups, bound = against_decentralised_bound(config, scenario, metrics["time_to_cover_all_s"])
        bound = "" if bound is None else f"{bound:.3f}"
        ratio = metrics["time_ratio"] if metrics["time_ratio"] is not None else float("inf")
        ratios.append(ratio)
        print(f"| {scenario.name} | {metrics['final_coverage']:.3f} | {ratio:.3f} | {metrics['collisions']} | "
              f"{metrics['stalled_robots']} | {groups} | {bound} | {time.monotonic() - started:.0f} s |", flush=True)
    print(f"median time / CAPT {statistics.median(ratios):.3f}, max {max(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
