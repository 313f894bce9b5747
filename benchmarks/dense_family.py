"""Two policies over many seeds of one dense-scene family: per scene and in the median, the time to cover every goal.

    .venv/bin/python benchmarks/dense_family.py [--kind clusters] [--robots 100] [--seeds 12] [--seed 0]
                                                [--policies A,B] [--jobs 2] [--max-time 60]

One scene is one sample: on the cluster scenes (gpg_core.dense_scenes: 4 start
groups out of range of each other, 4 goal groups between them) the time to the last
goal depends on which group's last trade comes late, and two policies that agree
on the bulk of a run differ on its end by up to a quarter, either way. A family's
median over many seeds says whether one policy is slower; three seeds do not.

For each seed of `--kind` this runs gpg-eval's rollout (gpg_core.evaluation.evaluate,
--max-time s at most, the shield on) of each policy and prints the time to cover every goal
(s, and x CAPT's makespan), the ratio B / A, then per policy the median, the scenes
not covered, the collisions and the sum of the covered scenes' times, and the ratio of the medians.

Seen here (2026-12-21, clusters, 100 robots, seeds 0-11, A = the exact policy,
B = the delayed one): medians 15.7 / 15.6 s (B / A 0.99), per scene B / A from
0.76 (seed 5) to 1.26 (seed 7), every goal covered, no collision.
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

from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.policy_folder import PolicyError, load_policy  # noqa: E402

POLICIES = f"{ROOT / 'policies' / 'single_integrator'},{ROOT / 'policies' / 'single_integrator_delayed'}"


def run_scene(folder: str, kind: str, robots: int, seed: int, max_time: float) -> dict:
    """gpg-eval's metrics of policy `folder` on dense scene `kind` of `robots` robots, seed `seed`, `max_time`
    simulated s at most."""
    metrics = evaluate(load_policy(folder), dense_scenario(kind, robots, seed=seed), max_time=max_time).metrics
    return {key: metrics[key] for key in ("final_coverage", "time_to_cover_all_s", "time_ratio", "collisions")}


def cover_time(metrics: dict) -> float:
    """The time to cover every goal (s); infinite when the run never did."""
    time = metrics["time_to_cover_all_s"]
    return float("inf") if time is None else float(time)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kind", default="clusters", choices=DENSE_KINDS)
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--seeds", type=int, default=12, help="scenes of the family (default 12)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--policies", default=POLICIES, help="two policy folders A,B (default: exact, delayed)")
    p.add_argument("--jobs", type=int, default=2, help="rollouts at once (default 2)")
    p.add_argument("--max-time", type=float, default=60.0, help="simulated s per rollout at most (default 60)")
    args = p.parse_args()
    folders = args.policies.split(",")
    if len(folders) != 2:
        p.error(f"--policies {args.policies}: expected two folders A,B")
    for folder in folders:
        try:
            load_policy(folder)  # a bad folder fails here, in one sentence, not in a worker
        except PolicyError as error:
            p.error(f"--policies: {error}")
    if args.seeds < 1 or args.robots < 2 or args.jobs < 1 or not args.max_time > 0:
        p.error("--seeds and --jobs must be >= 1, --robots >= 2, --max-time > 0")
    seeds = range(args.seed, args.seed + args.seeds)
    jobs = [(folder, seed) for seed in seeds for folder in folders]
    results: dict[tuple[str, int], dict] = {}
    with concurrent.futures.ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(run_scene, folder, args.kind, args.robots, seed, args.max_time): (folder, seed)
                   for folder, seed in jobs}
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            results[futures[future]] = future.result()
            print(f"  {done}/{len(jobs)} rollouts", file=sys.stderr, flush=True)
    names = [Path(folder).name for folder in folders]
    print(f"{args.kind}, {args.robots} robots, seeds {seeds.start}-{seeds.stop - 1}: A = {names[0]}, B = {names[1]}")
    print("| seed | A: s (x CAPT) | B: s (x CAPT) | B / A |")
    print("|---|---|---|---|")
    for seed in seeds:
        a, b = (results[folder, seed] for folder in folders)
        cells = [f"{cover_time(m):.1f} ({m['time_ratio']:.2f})" if math.isfinite(cover_time(m))
                 else f"not covered ({m['final_coverage']:.3f})" for m in (a, b)]
        covered = math.isfinite(cover_time(a)) and math.isfinite(cover_time(b))
        ratio = f"{cover_time(b) / cover_time(a):.2f}" if covered else "-"
        print(f"| {seed} | {cells[0]} | {cells[1]} | {ratio} |")
    medians = []
    for name, folder in zip(names, folders):
        runs = [results[folder, seed] for seed in seeds]
        times = [cover_time(m) for m in runs]
        medians.append(statistics.median(times))
        median = f"{medians[-1]:.2f} s" if math.isfinite(medians[-1]) else "- (half or more not covered)"
        print(f"{name}: median {median}, {sum(not math.isfinite(t) for t in times)} scenes not covered, "
              f"{sum(m['collisions'] for m in runs)} collisions, sum of the covered {sum(filter(math.isfinite, times)):.1f} s")
    if all(map(math.isfinite, medians)):
        print(f"median B / median A: {medians[1] / medians[0]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
