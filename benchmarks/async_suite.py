"""Real-time runs of a suite beside gpg-eval's runs of the same scenarios: the agreement table.

    .venv/bin/python benchmarks/async_suite.py --scenarios 'scenarios/dense_n30/*.json' --rate 1 [--hosts 0]
        [--lab '--loss 0.1 --delay 0.02:0.01'] [--lockstep]

For each scenario file: one gpg-swarm run without --lockstep at RATE x real
time (agents on simulated time; with --hosts H in the network laboratory, and
the laboratory's other flags in --lab), read back from its bag, and gpg-eval's
rollout of the same scenario (every assignment round charged its time; a
lockstep ROS run equals it step by step, tests/test_ros_swarm.py; --lockstep
runs that instead). Prints per scenario coverage, time to cover all goals
against CAPT (and, for scenes whose robots start in groups out of each other's
range, against the decentralised bound, gpg_core.assignment.groups), colliding pairs, robots that stalled (gpg_core.metrics), goals
held by two live robots at the end, expired commands and the achieved rate,
then the medians and the real-time-to-gpg-eval time ratio (1.000: they
agree).
"""
from __future__ import annotations

import argparse
import glob
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.assignment.groups import against_decentralised_bound  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402
from gpg_core.scenario import load_scenario  # noqa: E402
from gpg_ros.bag_analysis import read_bag  # noqa: E402
from benchmarks.profile_runtime import real_time_flags, real_time_label, use_own_domain  # noqa: E402


def run(scenario: str, policy: str, bag: Path, max_time: float, flags: list[str]) -> dict:
    command = [sys.executable, "-m", "gpg_ros.swarm", "--policy", policy, "--scenario", scenario, "--bag", str(bag),
               "--max-time", str(max_time), "--quiet", "--no-plots", *flags]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=7200)
    if result.returncode != 0:
        raise RuntimeError(f"{scenario}: gpg-swarm {' '.join(flags)} failed:\n{result.stderr[-2000:]}")
    bag_run = read_bag(bag)
    metrics = dict(bag_run.run.metrics)
    status = bag_run.live_status or {}
    metrics["held_twice"] = len(bag_run.goals_held_twice())
    metrics["expired"] = status.get("commands_expired", 0)
    metrics["rate"] = bag_run.rate_achieved
    return metrics


def cell(value, digits=3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenarios", default="scenarios/n100/F2-*.json", help="glob of scenario files")
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"))
    p.add_argument("--rate", type=float, default=0.25)
    p.add_argument("--hosts", type=int, default=0)
    p.add_argument("--max-time", type=float, default=60.0)
    p.add_argument("--lab", default="", help="more gpg-swarm flags for the real-time runs, e.g. '--loss 0.1'")
    p.add_argument("--lockstep", action="store_true", help="compare with lockstep gpg-swarm runs, not gpg-eval")
    args = p.parse_args()
    use_own_domain(localhost=not args.hosts)
    files = sorted(glob.glob(str(ROOT / args.scenarios) if not os.path.isabs(args.scenarios) else args.scenarios))
    if not files:
        print(f"no scenario files match {args.scenarios}", file=sys.stderr)
        return 2
    flags = real_time_flags(args.rate, args.hosts) + args.lab.split()
    other = "lockstep gpg-swarm" if args.lockstep else "gpg-eval"
    policy = load_policy(args.policy)
    print(f"{real_time_label(args.rate, args.hosts)} {args.lab} beside "
          f"{other}; policy {Path(args.policy).name}; {len(files)} scenarios")
    print(f"| scenario | N | real-time coverage | real-time time / CAPT | collisions | stalled | held twice | expired | "
          f"rate | {other} time / CAPT | real time / {other} | start groups | real time / decentralised bound |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    async_ratios, lock_ratios, relative = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k, scenario in enumerate(files):
            a = run(scenario, args.policy, Path(tmp) / f"async{k}_bag", args.max_time, flags)
            b = (run(scenario, args.policy, Path(tmp) / f"lock{k}_bag", args.max_time, ["--lockstep"]) if args.lockstep
                 else evaluate(policy, load_scenario(scenario), max_time=args.max_time).metrics)
            ratio = None if b is None or a["time_ratio"] is None or b["time_ratio"] is None \
                else a["time_ratio"] / b["time_ratio"]
            async_ratios.append(a["time_ratio"] if a["time_ratio"] is not None else float("inf"))
            if b is not None:
                lock_ratios.append(b["time_ratio"] if b["time_ratio"] is not None else float("inf"))
            if ratio is not None:
                relative.append(ratio)
            groups, bound = against_decentralised_bound(policy.config, load_scenario(scenario),
                                                        a["time_to_cover_all_s"])
            bound = "-" if bound is None else f"{bound:.3f}"
            print(f"| {a['scenario']} | {a['robots']} | {a['final_coverage']:.3f} | {cell(a['time_ratio'])} | "
                  f"{a['collisions']} | {a['stalled_robots']} | {a['held_twice']} | {a['expired']} | {cell(a['rate'], 2)} | "
                  f"{cell(b['time_ratio']) if b else '-'} | {cell(ratio)} | {groups} | {bound} |", flush=True)
    print(f"median real-time time / CAPT {statistics.median(async_ratios):.3f} (max {max(async_ratios):.3f})"
          + (f", {other} {statistics.median(lock_ratios):.3f} (max {max(lock_ratios):.3f})" if lock_ratios else "")
          + (f", real time / {other}: median {statistics.median(relative):.3f}, range {min(relative):.3f}-"
             f"{max(relative):.3f}" if relative else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
