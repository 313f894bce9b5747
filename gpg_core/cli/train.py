"""gpg-train: train a graph filter policy offline; OUT becomes a policy folder.

    gpg-train --robots 5 --dynamics single_integrator --time-budget 900 --out policies/mine
    gpg-train ... --resume          # continue after a kill, from OUT/checkpoint.pt
    gpg-train ... --threads 1       # one torch thread (two trainings side by side on 2 cores)
"""
from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import fields

from gpg_core.cli.errors import reports_user_errors
from gpg_core.delayed_filter import EXCHANGES
from gpg_core.dynamics import DYNAMICS
from gpg_core.observation import GOAL_SELECTIONS
from gpg_core.training import ALGOS, TrainConfig, TrainingError, train


def _robot_counts(text: str) -> tuple[int, ...]:
    try:
        counts = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a robot count or a comma list like 3,5,10, got {text!r}") from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"robot counts must be >= 1, got {text!r}")
    return counts


def parser() -> argparse.ArgumentParser:
    defaults = TrainConfig()
    p = argparse.ArgumentParser(prog="gpg-train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", type=_robot_counts, default=defaults.robots, help="N, or a comma list cycled per iteration (default 5)")
    p.add_argument("--dynamics", choices=DYNAMICS, default=defaults.dynamics)
    p.add_argument("--obstacles", type=int, default=defaults.obstacles, metavar="M", help="disk obstacles per episode")
    p.add_argument("--time-budget", type=float, default=defaults.time_budget, metavar="SECONDS", help="wall-clock training time")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder, becomes a policy folder")
    p.add_argument("--seed", type=int, default=defaults.seed)
    p.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.pt")
    p.add_argument("--algo", choices=ALGOS, default=defaults.algo, help="paper: plain REINFORCE (default %(default)s)")
    p.add_argument("--policy", choices=("gcn", "fc"), default=defaults.policy, help="gcn: GPG; fc: fully connected VPG baseline")
    p.add_argument("--exchange", choices=EXCHANGES, default=defaults.exchange,
                   help="exact (default): every filter hop exchanged within the step; delayed: one message per robot "
                        "per step, the k-hop term k steps late (gpg_core.delayed_filter)")
    for name in ("episodes", "episode_steps", "repeats", "hidden", "layers", "taps", "graph_k", "max_iterations"):
        p.add_argument("--" + name.replace("_", "-"), type=int, default=getattr(defaults, name))
    for name in ("gamma", "learning_rate", "init_log_std", "comm_radius", "mean_goal_weight", "coverage_weight", "goal_offset_max",
                 "dock_radius", "detour_clearance"):
        p.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(defaults, name))
    p.add_argument("--shield", action="store_true", help="train through the safety filter, as evaluation runs")
    p.add_argument("--goal-selection", choices=GOAL_SELECTIONS, default=defaults.goal_selection,
                   help="assigned (default: the assignment protocol, gpg_core.assignment) or nearest (paper)")
    p.add_argument("--threads", type=int, default=0, metavar="T",
                   help="torch threads (default: torch's, one per core). Two trainings side by side on 2 cores want "
                        "1 each: with torch's 2 each, two 900 s trainings here made 97 and 70 iterations, "
                        "with 1 each about 1000 and 500")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


@reports_user_errors("gpg-train", TrainingError)
def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.time_budget <= 0:
        parser().error("--time-budget must be positive")
    if args.threads < 0:
        parser().error("--threads must be >= 1 (or 0: torch's default)")
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    known = {f.name for f in fields(TrainConfig)}
    config = TrainConfig(**{k: v for k, v in vars(args).items() if k in known})
    config.command_line = "gpg-train " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    from gpg_core.progress import Progress

    policy = train(config, Progress(config.time_budget, "gpg-train", enabled=not args.quiet))
    record = policy.training
    print(f"gpg-train: {record['iterations']} iterations, {record['episodes_seen']} episodes in {record['wall_time_s']} s; "
          f"policy written to {config.out}" + (" (stopped early by a signal; --resume continues)" if record["interrupted"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
