"""Goal changes in real time: one scenario of several goal lists, run K times, each list against CAPT.

    .venv/bin/python benchmarks/goal_changes.py [--scenario scenarios/goal_changes/ring-grid-chevron-30.json]
        [--runs 5] [--rate 1] [--hosts 0] [--max-time 130]

Runs gpg-swarm without --lockstep (benchmarks/async_suite.run) `--runs` times
in a row and prints, per run, each goal list's time to cover from its arrival
against CAPT's makespan from where the robots stood then (gpg_core.evaluation
.goal_list_rows; "0.533 covered" where a list was not covered before the next
came or the run ended), colliding pairs, robots that stalled and expired
commands; then in how many runs every list was covered within 1.5 x CAPT.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.async_suite import run  # noqa: E402
from benchmarks.profile_runtime import real_time_flags, real_time_label, use_own_domain  # noqa: E402
from gpg_core.evaluation import goal_list_rows  # noqa: E402

WITHIN = 1.5  # the acceptance: each list covered within this many times CAPT's makespan


def list_cell(row: dict) -> str:
    if row["time_ratio"] is None:
        return f"{row['final_coverage']:.3f} covered"
    return f"{row['time_ratio']:.3f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=str(ROOT / "scenarios" / "goal_changes" / "ring-grid-chevron-30.json"))
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"))
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--hosts", type=int, default=0)
    p.add_argument("--max-time", type=float, default=130.0)
    args = p.parse_args()
    use_own_domain(150, 199)
    flags = real_time_flags(args.rate, args.hosts)
    rows, passed = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for index in range(args.runs):
            metrics = run(args.scenario, args.policy, Path(tmp) / f"bag{index}", args.max_time, flags)
            lists = goal_list_rows(metrics)
            ok = bool(lists) and all(r["time_ratio"] is not None and r["time_ratio"] <= WITHIN for r in lists)
            passed += ok
            rows.append((index + 1, lists, metrics))
            print(f"run {index + 1}: " + ", ".join(list_cell(r) for r in lists), file=sys.stderr, flush=True)
    count = max(len(lists) for _, lists, _ in rows)
    print(f"{Path(args.scenario).stem}, {real_time_label(args.rate, args.hosts)}; {args.runs} runs")
    print("| run | " + " | ".join(f"list {k}" for k in range(count)) + " | collisions | stalled | expired |")
    print("|---|" + "---|" * (count + 3))
    for index, lists, metrics in rows:
        cells = [list_cell(r) for r in lists] + ["-"] * (count - len(lists))
        print(f"| {index} | " + " | ".join(cells) + f" | {metrics['collisions']} | {metrics['stalled_robots']} | "
              f"{metrics['expired']} |")
    print(f"time of each list from its arrival / CAPT from where the robots stood; every list within {WITHIN} x: "
          f"{passed} of {args.runs} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
