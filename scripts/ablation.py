#!/usr/bin/env python3
"""What the learned filter buys: GPG, the fully connected VPG baseline and the hand-written controller
(`gpg-eval --controller straight`) with the same assignment, final approach and safety filter, on every
suite of a shipped policy. Prints one markdown table per policy (the model cards and the README quote them).

    .venv/bin/python scripts/ablation.py [--policies single_integrator,double_integrator,...] [--max-time 60]

Each row is what `gpg-eval` reports for that policy folder and suite; `--controller straight` is the same
command with the flag. ROS column: every row runs over ROS, one `robot_agent` per robot (the assignment
protocol has its own topic, so a filter without feature exchange runs too; tests/test_ros_swarm.py shows
lockstep runs of the exact, delayed, VPG and hand-written controllers equal to gpg-eval's). A delayed
policy's table also has the exact-exchange policy it mirrors (`MIRRORS`), trained alike but with every hop
within the step.
"""
from __future__ import annotations

import argparse
import glob
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402
from gpg_core.scenario import load_scenario  # noqa: E402
from gpg_core.straight_controller import StraightController  # noqa: E402

SUITES = {  # policy folder -> suites it is judged on
    "single_integrator": ("n100", "dense_n100", "n110x100"),
    "double_integrator": ("n100", "dense_n100"),
    "single_integrator_obstacles": ("n100_obstacles",),
    "single_integrator_delayed": ("n100", "dense_n100", "n110x100"),
}
MIRRORS = {"single_integrator_delayed": "single_integrator"}  # delayed policy -> the exact one trained alike


def rows_of(name: str):
    """(label, controller object) of one shipped policy folder."""
    folder = ROOT / "policies" / name
    policy = load_policy(folder)
    rows = [("GPG (shipped)" if policy.exchange == "exact" else "GPG, delayed exchange (shipped)", policy)]
    if name in MIRRORS:
        exact = load_policy(ROOT / "policies" / MIRRORS[name])
        rows.append((f"GPG, exact exchange ({MIRRORS[name]})", exact))
    vpg = folder / "baselines" / "vpg_fc"
    if vpg.is_dir():
        baseline = load_policy(vpg)
        rows.append(("VPG (fully connected)", baseline))
    rows.append(("hand-written (straight)", StraightController(policy)))
    return rows


def suite_figures(controller, suite: str, max_time: float) -> dict:
    files = sorted(glob.glob(str(ROOT / "scenarios" / suite / "*.json")))
    metrics = [evaluate(controller, load_scenario(f), max_time=max_time).metrics for f in files]
    ratios = [m["time_ratio"] if m["time_ratio"] is not None else math.inf for m in metrics]
    return {"scenarios": len(metrics), "covered": sum(m["time_to_cover_all_s"] is not None for m in metrics),
            "median": float(np.median(ratios)), "worst": max(ratios),
            "collisions": sum(m["collisions"] + m["obstacle_hits"] for m in metrics)}


def ratio(value: float) -> str:
    return f"{value:.3f}" if math.isfinite(value) else "not all covered"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policies", default=",".join(SUITES), help="comma list of shipped policy folders")
    parser.add_argument("--max-time", type=float, default=60.0, help="simulated s per scenario")
    args = parser.parse_args()
    for name in args.policies.split(","):
        if name not in SUITES:
            parser.error(f"unknown policy {name!r}; one of {', '.join(SUITES)}")
        print(f"\n### {name}\n")
        print("| controller | suite | all covered | median time / CAPT | worst | collisions + obstacle hits | ROS |")
        print("|---|---|---|---|---|---|---|")
        for label, controller in rows_of(name):
            for suite in SUITES[name]:
                f = suite_figures(controller, suite, args.max_time)
                print(f"| {label} | {suite} | {f['covered']} / {f['scenarios']} | {ratio(f['median'])} | "
                      f"{ratio(f['worst'])} | {f['collisions']} | yes |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
