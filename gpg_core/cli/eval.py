"""gpg-eval: evaluate a policy on scenario files against CAPT.

    gpg-eval --policy policies/single_integrator --scenario scenarios/n100/*.json --out runs/eval
    gpg-eval --policy policies/single_integrator --scenario scenarios/n110x100/*.json --out runs/kill --kill 3:5 --kill 8:5
    gpg-eval --policy policies/single_integrator --scenario scenarios/n100/*.json --out runs/loss --loss 0.3 --seed 1
    gpg-eval --policy policies/single_integrator --controller straight --scenario scenarios/dense_n100/*.json --out runs/hand

Faults (--kill, --join, --loss) run every robot's own RobotController, messages passed between them (gpg_core.faults).
Every round of the assignment protocol costs --round-time of simulated time (gpg_core.assignment.batched).

Writes OUT/<name>/{trajectory.npz, metrics.json, trajectory.png} per scenario and
OUT/{summary.md, summary.json, coverage.png, time_to_goals.png}.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from gpg_core.assignment.notes import memory_problem, scene_notes
from gpg_core.cli.errors import reports_user_errors
from gpg_core.evaluation import evaluate, summarize, summary_table, write_run
from gpg_core.faults import EvalFaults, FaultError, parse_kill
from gpg_core.policy_folder import PolicyError, load_policy
from gpg_core.progress import Progress
from gpg_core.scenario import ScenarioError, load_scenario
from gpg_core.straight_controller import CONTROLLERS, StraightController


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gpg-eval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, metavar="DIR", help="policy folder")
    p.add_argument("--controller", choices=CONTROLLERS, default="policy",
                   help="policy: the trained filter (default); straight: the hand-written controller (straight at the "
                        "held goal) with the policy's assignment, final approach and safety filter")
    p.add_argument("--scenario", required=True, nargs="+", metavar="FILE", help="scenario files (JSON or YAML)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--max-time", type=float, default=60.0, metavar="S", help="simulated seconds per scenario (default 60)")
    p.add_argument("--hold-time", type=float, default=2.0, metavar="S", help="stop once all goals stayed covered this long")
    p.add_argument("--no-shield", action="store_true", help="run the raw policy, without the safety filter")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--round-time", type=float, default=None, metavar="S",
                   help="simulated s each round of the assignment protocol costs (default: the policy's "
                        "assignment.round_time_s; it must divide the control step)")
    faults = p.add_argument_group("faults (simulated s)")
    faults.add_argument("--kill", action="append", default=[], metavar="I:T",
                        help="robot I stops acting and sending at T s and stays where it is (repeatable)")
    faults.add_argument("--join", action="append", default=[], metavar="I:T",
                        help="robot I stands silent at its start until T s, then starts (repeatable)")
    faults.add_argument("--loss", type=float, default=0.0, metavar="P",
                        help="each copy of a feature message to each receiver lost with probability P")
    faults.add_argument("--copies", type=int, default=1, metavar="K",
                        help="copies sent of each feature message, the message lost only when all are "
                             "(robot_agent's feature_repeats: 1 in lockstep, 2 in real time); default 1")
    faults.add_argument("--seed", type=int, default=0, help="of the message losses")
    return p


def with_round_time(policy, round_time: float):
    """`policy` whose assignment rounds cost `round_time` s each (PolicyError when it does not divide dt)."""
    try:
        spec = dataclasses.replace(policy.config.assignment, round_time_s=float(round_time))
        spec.rounds_per_step(policy.config.dynamics.dt)
    except ValueError as error:
        raise PolicyError(f"--round-time {round_time:g}: {error}") from None
    return dataclasses.replace(policy, config=dataclasses.replace(policy.config, assignment=spec))


@reports_user_errors("gpg-eval", FaultError)
def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.max_time <= 0:
        parser().error("--max-time must be positive")
    if args.controller == "straight" and (args.kill or args.join or args.loss):
        parser().error("--controller straight runs every robot at once and has no messages: --kill, --join and "
                       "--loss need the policy's exchange rounds")
    policy = load_policy(args.policy)
    if args.round_time is not None:
        policy = with_round_time(policy, args.round_time)
    if args.controller == "straight":
        policy = StraightController(policy)
    scenarios = [load_scenario(path) for path in args.scenario]  # all validated before any run starts
    faults = EvalFaults(loss=args.loss, seed=args.seed, copies=args.copies, kills=dict(parse_kill(text) for text in args.kill),
                        joins=dict(parse_kill(text, "--join") for text in args.join))
    for scenario in scenarios:
        faults.check(scenario.num_robots)
        problem = memory_problem(policy.config, scenario.num_robots)
        if problem:
            raise ScenarioError(f"{scenario.name}: {problem}")
        for note in scene_notes(policy.config, scenario):
            print(f"gpg-eval: note: {scenario.name}: {note}", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(len(scenarios), "gpg-eval", interval=0.0)
    runs, metrics = [], []
    for done, scenario in enumerate(scenarios):
        started = time.monotonic()
        run = evaluate(policy, scenario, max_time=args.max_time, shield=not args.no_shield, hold_time=args.hold_time,
                       faults=faults)
        run.metrics["wall_time_s"] = round(time.monotonic() - started, 2)
        folder = write_run(run, out)
        if not args.no_plots:
            from gpg_core.plots import plot_trajectories

            plot_trajectories(run.t, run.positions, scenario.goals, scenario.obstacles, scenario.name, folder / "trajectory.png")
        runs.append(run)
        metrics.append(run.metrics)
        if run.metrics["stalled_robots"]:
            print(f"gpg-eval: note: {scenario.name}: {run.metrics['stalled_robots']} robots stood still over 2 s "
                  f"away from any goal while goals went uncovered ({run.metrics['stalled_robot_s']} robot-s)",
                  file=sys.stderr)
        if run.metrics.get("goals_held_twice") and run.metrics["final_coverage"] < 1.0:
            held = "; ".join(f"goal {goal}: robots {robots}" for goal, robots in run.metrics["goals_held_twice"].items())
            print(f"gpg-eval: note: {scenario.name}: goals held by more than one robot at the end ({held}): their "
                  f"tables never agreed, most likely robots out of each other's reach (docs/assignment.md)",
                  file=sys.stderr)
        if run.metrics.get("blocked_goals"):
            print(f"gpg-eval: note: {scenario.name}: goals {run.metrics['blocked_goals']} are blocked by stopped "
                  f"robots (no robot can reach them without touching one)", file=sys.stderr)
        progress.update(done + 1, f"{scenario.name}: coverage {run.metrics['final_coverage']:.3f}, "
                                  f"collisions {run.metrics['collisions']}, {run.metrics['wall_time_s']} s")
    progress.close()
    table = summary_table(metrics)
    totals = summarize(metrics)
    (out / "summary.md").write_text(f"policy: {args.policy}, controller: {args.controller}, shield: {not args.no_shield}"
                                    f"\n\n{table}\n")
    (out / "summary.json").write_text(json.dumps({"policy": args.policy, "controller": args.controller,
                                                  "shield": not args.no_shield,
                                                  "totals": totals, "scenarios": metrics}, indent=1))
    if not args.no_plots:
        from gpg_core.plots import plot_coverage, plot_time_to_goals

        plot_coverage({r.scenario.name: (r.t, r.coverage) for r in runs}, out / "coverage.png",
                      {m["scenario"]: m["capt_makespan_s"] for m in metrics})
        plot_time_to_goals(metrics, out / "time_to_goals.png")
    print(table)
    print(f"gpg-eval: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
