"""gpg-card: write a policy folder's MODEL_CARD.md from its training record and evaluations.

    gpg-card policies/single_integrator --eval runs/si_n100 --eval runs/si_n100_noshield

Reads policy.json (config, training command), training_log.csv (curves, drawn
to training_curves.png) and each evaluation folder's summary.json/summary.md.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from gpg_core.cli.errors import reports_user_errors
from gpg_core.policy_folder import CONFIG_FILE, load_policy
from gpg_core.training import LOG_FILE


def training_section(folder: Path, record: dict) -> list[str]:
    lines = ["## Training", ""]
    command = record.get("command_line") or "(not recorded)"
    lines += ["Reproduce with:", "", "```", command, "```", ""]
    keys = ("robots", "dynamics", "obstacles", "algo", "policy", "episodes", "repeats", "episode_steps", "gamma",
            "learning_rate", "hidden", "layers", "taps", "graph_k", "goal_weight", "collision_weight",
            "mean_goal_weight", "coverage_weight", "shield", "goal_selection", "seed", "iterations", "episodes_seen",
            "wall_time_s", "code_version")
    lines += ["| setting | value |", "|---|---|"] + [f"| {k} | {record.get(k)} |" for k in keys if k in record]
    log = folder / LOG_FILE
    if log.is_file():
        from gpg_core.plots import plot_training_curves, read_training_log

        plot_training_curves({folder.name: log}, folder / "training_curves.png")
        columns = read_training_log(log)
        seen = [(t, c) for t, c in zip(columns["wall_time_s"], columns["eval_coverage"]) if c == c]
        reached = next((t for t, c in seen if c >= 0.95), None)
        lines += ["", "![training curves](training_curves.png)", ""]
        if seen:
            lines.append(f"Validation coverage (64 fixed random episodes of {int(columns['robots'][-1])} robots, mean action, "
                         f"{'through the shield' if record.get('shield') else 'no shield'}): last {seen[-1][1]:.3f}, best {max(c for _, c in seen):.3f}; "
                         + (f"first >= 0.95 after {reached / 60:.1f} min." if reached is not None else "never >= 0.95."))
    return lines


def deployment_section(config, record: dict) -> list[str]:
    """What the policy was trained with beside what its policy.json deploys (they should agree)."""
    detour = record.get("detour_clearance")
    if detour is not None and not record.get("obstacles"):
        detour = 0.0  # gpg-train applies the detour only when it trains with obstacles
    rows = [
        ("goal selection", record.get("goal_selection"), config.observation.goal_selection),
        ("assignment round s, links, slots", _protocol(record.get("assignment")),
         _protocol(config.assignment.to_dict()) if config.observation.goal_selection == "assigned" else "-"),
        ("final approach radius m", record.get("dock_radius"), config.dock_radius),
        ("obstacle detour clearance m", detour, config.observation.detour_clearance),
        ("safety filter", record.get("shield"), "on (gpg-eval, robot_agent)"),
    ]
    lines = ["", "## Trained with / deployed with", "", "| setting | in training | in policy.json |", "|---|---|---|"]
    lines += [f"| {name} | {'(not recorded)' if trained is None else trained} | {deployed} |" for name, trained, deployed in rows]
    return lines


def _protocol(spec: dict | None) -> str | None:
    """The assignment protocol's round time, links and slots of a policy.json `assignment` (None: not recorded)."""
    return None if not spec else f"{spec.get('round_time_s')}, {spec.get('links')}, {spec.get('slots')}"


def comparison_section(folder: Path, entries: list[str]) -> list[str]:
    """Training curves of this policy beside other runs (the paper's Fig. 2) and their validation figures."""
    from gpg_core.plots import plot_training_curves, read_training_log

    logs = {"GPG (this policy)": folder / LOG_FILE}
    for entry in entries:
        name, _, path = entry.rpartition("=")  # names may contain "=", paths rarely do
        if not path or not Path(path).is_file():
            raise FileNotFoundError(f"--compare {entry!r}: expected NAME=path/to/training_log.csv")
        logs[name] = Path(path)
    plot_training_curves(logs, folder / "training_curves_comparison.png")
    lines = ["", "### Compared with other runs on the same budget", "",
             "![training curves compared](training_curves_comparison.png)", "",
             "| run | iterations | minutes | last validation coverage | best | first >= 0.95 [min] |", "|---|---|---|---|---|---|"]
    for name, path in logs.items():
        columns = read_training_log(path)
        seen = [(t, c) for t, c in zip(columns["wall_time_s"], columns["eval_coverage"]) if c == c]
        reached = next((t / 60 for t, c in seen if c >= 0.95), None)
        lines.append(f"| {name} | {int(columns['iteration'][-1])} | {columns['wall_time_s'][-1] / 60:.1f} | "
                     f"{seen[-1][1]:.3f} | {max(c for _, c in seen):.3f} | {'-' if reached is None else f'{reached:.1f}'} |")
    return lines


@reports_user_errors("gpg-card")
def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpg-card", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", metavar="DIR")
    p.add_argument("--eval", action="append", default=[], metavar="DIR", help="a gpg-eval output folder (repeatable)")
    p.add_argument("--compare", action="append", default=[], metavar="NAME=LOG",
                   help="another run's training_log.csv drawn beside this policy's (repeatable), e.g. VPG=...")
    p.add_argument("--notes", default="", help="a paragraph of observations to include")
    args = p.parse_args(argv)
    folder = Path(args.policy)
    policy = load_policy(folder)
    description = json.loads((folder / CONFIG_FILE).read_text())
    config = policy.config
    lines = [
        f"# Model card: {folder.name}",
        "",
        f"GPG graph-filter policy for unlabeled goal coverage, {config.dynamics.kind.replace('_', ' ')} dynamics "
        f"(dt {config.dynamics.dt} s, v_max {config.dynamics.v_max} m/s"
        + (f", a_max {config.dynamics.a_max} m/s^2" if config.dynamics.kind == "double_integrator" else "")
        + f"), robot radius {config.robot_radius} m. Runs on any N; "
        + (f"robots exchange {description['filter']['exchange_rounds']} feature vectors with their {config.graph_k} "
           "graph neighbours per step." if policy.exchange == "exact" else
           f"each robot sends one feature message per step to its {config.graph_k} graph neighbours, and the filter's "
           "k-hop terms come k steps late (delayed exchange, gpg_core.delayed_filter)."),
        "",
        f"Observation: {config.observation.n_goals} candidate goals ({config.observation.goal_selection}), "
        f"{config.observation.n_robots} nearest robots, {config.observation.n_obstacles} obstacles within "
        f"{config.observation.sense_radius} m" + (", own velocity" if config.observation.include_velocity else "")
        + f"; filter: {description['filter']['layers']} layers, taps {description['filter']['taps']}, widths "
        f"{description['filter']['widths']}. Weights: `weights.npz` (numpy, no pickle).",
        "",
        "Intended use: starts and goals pairwise at least 0.4 m apart, goal radius 0.1 m. Evaluations run the mean action "
        "through the decentralised safety filter unless marked otherwise.",
        "",
    ]
    lines += training_section(folder, policy.training)
    lines += deployment_section(config, policy.training)
    if args.compare:
        lines += comparison_section(folder, args.compare)
    for eval_folder in map(Path, args.eval):
        summary = json.loads((eval_folder / "summary.json").read_text())
        table = (eval_folder / "summary.md").read_text().split("\n", 2)[-1].strip()
        totals = summary["totals"]
        lines += ["", f"## Evaluation: {eval_folder.name} (shield {'on' if summary['shield'] else 'off'})", "",
                  f"Reproduce: `gpg-eval --policy {summary['policy']} --scenario ... --out {eval_folder}`"
                  + ("" if summary["shield"] else " --no-shield") + ".", "",
                  f"Mean final coverage {totals['mean_coverage']:.3f}; all goals covered in {totals['all_covered']} of "
                  f"{totals['scenarios']}; median time ratio to CAPT "
                  f"{totals['median_time_ratio'] if totals['median_time_ratio'] is not None else 'n/a (most scenarios never fully covered)'}; collisions "
                  f"{totals['collisions']}; obstacle hits {totals['obstacle_hits']}.", "", table]
        for figure in ("time_to_goals", "coverage"):
            source = eval_folder / f"{figure}.png"
            if source.is_file():
                shutil.copyfile(source, folder / f"{eval_folder.name}_{figure}.png")
                lines += ["", f"![{figure.replace('_', ' ')}]({eval_folder.name}_{figure}.png)"]
    if args.notes:
        lines += ["", "## Notes", "", args.notes]
    (folder / "MODEL_CARD.md").write_text("\n".join(lines) + "\n")
    print(f"gpg-card: wrote {folder / 'MODEL_CARD.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
