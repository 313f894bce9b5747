"""Robots that stop, in gpg-eval: 110 robots for 100 goals, ten goal holders stopped at a third of CAPT's makespan.

    .venv/bin/python benchmarks/robot_loss.py [--max-time 60] [--policy policies/single_integrator]

Scenes: the F2 grid formation (scenarios/n110x100) and dense scenes made here as
`gpg-scenarios --robots 110 --goals 100 --dense uniform,gaussian --seed 1 --seeds 2`
would write them. Robots 3, 13, ..., 93 (each holding a goal at the start) stop
acting and sending at T = CAPT makespan / 3, as `gpg-eval --kill 3:T --kill 13:T ...`
does (every robot on its own RobotController, gpg_core.faults). Prints coverage,
time / CAPT (of the best 100 robots) and collisions per scene.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.capt import capt_plan  # noqa: E402
from gpg_core.dense_scenes import dense_scenario  # noqa: E402
from gpg_core.evaluation import evaluate  # noqa: E402
from gpg_core.faults import EvalFaults  # noqa: E402
from gpg_core.policy_folder import load_policy  # noqa: E402
from gpg_core.scenario import load_scenario  # noqa: E402

STOPPED = tuple(range(3, 100, 10))


def scenes():
    yield load_scenario(ROOT / "scenarios" / "n110x100" / "F2-grid-110x100.json")
    for kind in ("uniform", "gaussian"):
        for seed in (1, 2):
            yield dense_scenario(kind, 110, seed=seed, goal_count=100)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--max-time", type=float, default=60.0, help="simulated s per scene")
    parser.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"), help="policy folder")
    args = parser.parse_args()
    policy = load_policy(args.policy)
    print("| scene | stopped at [s] | coverage | time / CAPT | collisions |")
    print("|---|---|---|---|---|")
    for scenario in scenes():
        at = round(capt_plan(scenario.starts, scenario.goals, policy.config.dynamics.v_max,
                             scenario.robot_radius).makespan / 3, 1)
        run = evaluate(policy, scenario, max_time=args.max_time, faults=EvalFaults(kills={r: at for r in STOPPED}))
        m = run.metrics
        ratio = f"{m['time_ratio']:.3f}" if m["time_ratio"] is not None else "not all covered"
        print(f"| {scenario.name} | {at} | {m['final_coverage']:.3f} | {ratio} | {m['collisions']} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
