"""Scenes whose robots start in groups out of each other's reach, against the decentralised bound, over many seeds.

    .venv/bin/python benchmarks/start_groups.py [--kind clusters] [--robots 30,50,100] [--seeds 24] [--seed 0]
                                                [--policy DIR] [--jobs 2] [--max-time 60]

For every size and seed this runs gpg-eval's rollout (gpg_core.evaluation.evaluate,
rounds charged, the shield on) of one dense scene of `--kind`
(gpg_core.dense_scenes) and divides its time to cover every goal by the
decentralised bound of the scene (gpg_core.assignment.groups: each start group
drives its own CAPT plan and groups that come within reach replan together at
once; a scene that starts in one group is divided by CAPT's makespan). A scene
not covered counts as infinitely slow. Printed per size: the median, mean and
largest ratio, the scenes above 1.1 (the issue's target), the robots that
stalled, and each seed's ratio. On the cluster scenes a small change to the
protocol moves single scenes by +-0.3 either way: compare versions on the
median of many seeds, side by side on one machine (the rollouts are
deterministic, so any two runs of one version print the same).
"""
from __future__ import annotations

import argparse
import concurrent.futures
import math
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.assignment.groups import against_decentralised_bound  # noqa: E402
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.policy_folder import PolicyError, load_policy  # noqa: E402

TARGET = 1.1  # the bound for scenes that start apart: time within 1.1 x the decentralised bound


def run_scene(folder: str, kind: str, robots: int, seed: int, max_time: float) -> tuple[float, int]:
    """(time to cover / bound, robots stalled) of policy `folder` on dense scene `kind`, `robots`, `seed`."""
    policy = load_policy(folder)
    scenario = dense_scenario(kind, robots, seed=seed)
    metrics = evaluate(policy, scenario, max_time=max_time).metrics
    time = metrics["time_to_cover_all_s"]
    _, ratio = against_decentralised_bound(policy.config, scenario, time)
    if ratio is None:  # one start group (CAPT's makespan is the bound) or never covered
        ratio = math.inf if time is None else metrics["time_ratio"]
    return ratio, metrics["stalled_robots"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kind", default="clusters", choices=DENSE_KINDS)
    p.add_argument("--robots", default="30,50,100", help="sizes, comma-separated (default 30,50,100)")
    p.add_argument("--seeds", type=int, default=24, help="scenes per size (default 24)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"))
    p.add_argument("--jobs", type=int, default=2, help="rollouts at once (default 2)")
    p.add_argument("--max-time", type=float, default=60.0, help="simulated s per rollout at most (default 60)")
    args = p.parse_args()
    try:
        sizes = [int(size) for size in args.robots.split(",")]
    except ValueError:
        p.error(f"--robots {args.robots!r}: expected sizes such as 30,50,100")
    if args.seeds < 1 or args.jobs < 1 or min(sizes) < 2 or not args.max_time > 0:
        p.error("--seeds and --jobs must be >= 1, every size >= 2, --max-time > 0")
    try:
        load_policy(args.policy)  # a bad folder fails here, in one sentence, not in a worker
    except PolicyError as error:
        p.error(f"--policy: {error}")
    seeds = range(args.seed, args.seed + args.seeds)
    jobs = [(size, seed) for size in sizes for seed in seeds]
    results = {}
    with concurrent.futures.ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(run_scene, args.policy, args.kind, size, seed, args.max_time): (size, seed)
                   for size, seed in jobs}
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            results[futures[future]] = future.result()
            print(f"  {done}/{len(jobs)} rollouts", file=sys.stderr, flush=True)
    print(f"{args.kind}, seeds {seeds.start}-{seeds.stop - 1}, policy {Path(args.policy).name}: time to cover / "
          f"decentralised bound")
    print(f"| robots | median | mean | largest | above {TARGET} | stalled | per seed |")
    print("|---|---|---|---|---|---|---|")
    for size in sizes:
        ratios = [results[size, seed][0] for seed in seeds]
        stalled = sum(results[size, seed][1] for seed in seeds)
        per_seed = " ".join(f"{r:.2f}" if math.isfinite(r) else "inf" for r in ratios)
        print(f"| {size} | {statistics.median(ratios):.3f} | {statistics.mean(ratios):.3f} | {max(ratios):.3f} | "
              f"{sum(r > TARGET for r in ratios)} of {len(ratios)} | {stalled} | {per_seed} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
