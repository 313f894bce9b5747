"""Asynchronous runs of a formation suite beside lockstep runs of the same scenarios.

    .venv/bin/python benchmarks/async_suite.py --scenarios 'scenarios/n100/F2-*.json' --rate 0.25 [--hosts 0]

For each scenario file: one gpg-swarm run without --lockstep at RATE x real
time (agents on simulated time; with --hosts H in the network laboratory) and
one lockstep run, both with bags; prints per scenario coverage, time to cover
all goals against CAPT, colliding pairs, goals held by two live robots at the
end, expired commands and the achieved rate, then the medians and the
asynchronous-to-lockstep time ratio. Everything is read back from the bags.
"""
from __future__ import annotations

import argparse
import glob
import os
import random
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_ros.bag_analysis import read_bag  # noqa: E402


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
    p.add_argument("--no-lockstep", action="store_true", help="skip the lockstep runs")
    args = p.parse_args()
    os.environ["ROS_DOMAIN_ID"] = os.environ.get("GPG_BENCH_DOMAIN", str(random.randint(200, 230)))
    if not args.hosts:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    files = sorted(glob.glob(str(ROOT / args.scenarios) if not os.path.isabs(args.scenarios) else args.scenarios))
    if not files:
        print(f"no scenario files match {args.scenarios}", file=sys.stderr)
        return 2
    flags = ["--rate", str(args.rate)] + (["--hosts", str(args.hosts)] if args.hosts else [])
    print(f"asynchronous at rate {args.rate:g}{f' on {args.hosts} lab hosts' if args.hosts else ''} beside lockstep; "
          f"policy {Path(args.policy).name}; {len(files)} scenarios")
    print("| scenario | N | async coverage | async time / CAPT | collisions | held twice | expired | rate | "
          "lockstep time / CAPT | async / lockstep |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    async_ratios, lock_ratios, relative = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k, scenario in enumerate(files):
            a = run(scenario, args.policy, Path(tmp) / f"async{k}_bag", args.max_time, flags)
            b = None if args.no_lockstep else run(scenario, args.policy, Path(tmp) / f"lock{k}_bag", args.max_time,
                                                   ["--lockstep"])
            ratio = None if b is None or a["time_ratio"] is None or b["time_ratio"] is None \
                else a["time_ratio"] / b["time_ratio"]
            async_ratios.append(a["time_ratio"] if a["time_ratio"] is not None else float("inf"))
            if b is not None:
                lock_ratios.append(b["time_ratio"] if b["time_ratio"] is not None else float("inf"))
            if ratio is not None:
                relative.append(ratio)
            print(f"| {a['scenario']} | {a['robots']} | {a['final_coverage']:.3f} | {cell(a['time_ratio'])} | "
                  f"{a['collisions']} | {a['held_twice']} | {a['expired']} | {cell(a['rate'], 2)} | "
                  f"{cell(b['time_ratio']) if b else '-'} | {cell(ratio)} |", flush=True)
    print(f"median async time / CAPT {statistics.median(async_ratios):.3f}"
          + (f", lockstep {statistics.median(lock_ratios):.3f}" if lock_ratios else "")
          + (f", async / lockstep median {statistics.median(relative):.3f}" if relative else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
