"""How far a lockstep ROS run strays from gpg-eval's rollout of the same policy and scenario, step by step.

    .venv/bin/python benchmarks/lockstep_exactness.py [--robots 100] [--shape ring] [--distance F2]
        [--max-time 20] [--policies policies/single_integrator,policies/single_integrator_delayed]

For each policy: a lockstep gpg-swarm run of the formation (real DDS, bag
recorded, a DDS domain of its own with localhost discovery) and gpg-eval's
rollout of the same scenario file; from the bag's poses and the rollout's
trajectory it prints the largest distance between the two positions of any
robot (m) over all steps, the first step at which it passes 1e-4 m (the
tolerance the tests hold at 10 robots), and both runs' coverage, time to cover
and collisions (the ROS run's from its bag's poses), with the ROS run's
simulated-to-wall ratio.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import run_environment  # noqa: E402
from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.scenario import save_scenario  # noqa: E402
from gpg_ros.bag_analysis import read_bag  # noqa: E402

TOLERANCE_M = 1e-4


def run(module: str, args: list[str], env=None) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=ROOT, env=env,
                            timeout=7200)
    if result.returncode != 0:
        raise RuntimeError(f"{module} failed:\n{result.stderr[-2000:]}")
    return result


def compare(policy: Path, scenario: Path, max_time: float, workdir: Path) -> dict:
    """Both runs of `policy` on `scenario` and how far apart they are."""
    env = run_environment()
    bag = workdir / f"{policy.name}_bag"
    run("gpg_ros.swarm", ["--policy", str(policy), "--scenario", str(scenario), "--bag", str(bag), "--lockstep",
                          "--max-time", str(max_time), "--quiet", "--no-plots"], env)
    out = workdir / f"{policy.name}_eval"
    run("gpg_core.cli.eval", ["--policy", str(policy), "--scenario", str(scenario), "--out", str(out),
                              "--max-time", str(max_time), "--no-plots"])
    recorded = read_bag(bag)
    reference = np.load(next(out.glob("*/trajectory.npz")))["positions"]
    steps = min(len(recorded.run.positions), len(reference))
    gap = np.linalg.norm(recorded.run.positions[:steps] - reference[:steps], axis=-1).max(axis=-1)  # [T] m
    beyond = np.flatnonzero(gap > TOLERANCE_M)
    evaluated = json.loads(next(out.glob("*/metrics.json")).read_text())
    status = recorded.live_status  # the last status the bag has (on a loaded machine not always the final one)
    return {"policy": policy.name, "steps": steps, "max_gap_m": float(gap.max()),
            "first_step_beyond": int(beyond[0]) if len(beyond) else None,
            "ros": recorded.run.metrics, "eval": evaluated, "ratio": status["sim_time_s"] / status["wall_time_s"]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--shape", default="ring")
    p.add_argument("--distance", default="F2")
    p.add_argument("--max-time", type=float, default=20.0, help="simulated s (default 20: a whole run at N = 100)")
    p.add_argument("--policies", default="policies/single_integrator,policies/single_integrator_delayed")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = save_scenario(formation_scenario(args.shape, args.robots, args.distance),
                                 Path(tmp) / f"{args.shape}{args.robots}.json")
        print(f"lockstep gpg-swarm against gpg-eval, {scenario.stem} at {args.distance}, {args.max_time:g} s simulated")
        print("| policy | steps | largest gap [m] | first step > 1e-4 m | coverage ROS / eval | time to cover ROS / eval [s]"
              " | collisions ROS / eval | sim/wall |")
        print("|---|---|---|---|---|---|---|---|")
        for policy in [ROOT / p for p in args.policies.split(",")]:
            f = compare(policy, scenario, args.max_time, Path(tmp))
            ros, ev = f["ros"], f["eval"]
            print(f"| {f['policy']} | {f['steps']} | {f['max_gap_m']:.2e} | {f['first_step_beyond'] if f['first_step_beyond'] is not None else '-'}"
                  f" | {ros['final_coverage']:.3f} / {ev['final_coverage']:.3f} | {ros['time_to_cover_all_s']:.1f} / {ev['time_to_cover_all_s']:.1f}"
                  f" | {ros['collisions']} / {ev['collisions']} | {f['ratio']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
