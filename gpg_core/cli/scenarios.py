"""gpg-scenarios: write the evaluation scenario files (formation suite, obstacle suite).

    gpg-scenarios --robots 100 --out scenarios/n100
    gpg-scenarios --robots 100 --obstacles 4 --out scenarios/n100_obstacles
    gpg-scenarios --robots 100 --shuffle-goals --out scenarios/n100_shuffled
    gpg-scenarios --robots 100 --dense uniform,gaussian,clusters,circle,two_lines --seeds 3 --out scenarios/dense_n100
    gpg-scenarios --robots 110 --goals 100 --distances F2 --out scenarios/n110x100
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gpg_core.cli.errors import reports_user_errors
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario
from gpg_core.formations import FORMATION_GAPS, SHAPES, formation_scenario, obstacle_scenario
from gpg_core.scenario import save_scenario

DEFAULT_SHAPES = "ring,bar,chevron,grid,two_groups,cross"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gpg-scenarios", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", type=int, required=True, metavar="N")
    p.add_argument("--goals", type=int, default=None, metavar="M",
                   help="goals per scenario (default N): M < N leaves spare robots, M > N free goals")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--shapes", default=DEFAULT_SHAPES, help=f"comma list of {', '.join(SHAPES)}")
    p.add_argument("--distances", default=",".join(FORMATION_GAPS), help="comma list of F1, F2, F3")
    p.add_argument("--obstacles", type=int, default=0, metavar="M", help="disk obstacles between block and goals")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shuffle-goals", action="store_true",
                   help="goal lists in random order (seeded), so robot n does not start with a goal near it")
    p.add_argument("--dense", default="", metavar="KINDS",
                   help=f"instead of formations: dense scenes, robots starting among their goals (comma list of "
                        f"{', '.join(DENSE_KINDS)}; gpg_core.dense_scenes)")
    p.add_argument("--seeds", type=int, default=1, metavar="S", help="dense scenes: seeds --seed .. --seed + S - 1")
    return p


def dense_suite(args, kinds: list[str]) -> list:
    """The dense scenes of --dense: every kind at every seed."""
    return [dense_scenario(kind, args.robots, seed, goal_count=args.goals) for kind in kinds
            for seed in range(args.seed, args.seed + args.seeds)]


@reports_user_errors("gpg-scenarios")
def main(argv=None) -> int:
    args = parser().parse_args(argv)
    shapes = [s for s in args.shapes.split(",") if s]
    distances = [d for d in args.distances.split(",") if d]
    unknown = [s for s in shapes if s not in SHAPES] + [d for d in distances if d not in FORMATION_GAPS]
    if unknown:
        parser().error(f"unknown shapes or distances: {', '.join(unknown)}")
    if args.robots < 1 or (args.goals is not None and args.goals < 1):
        parser().error("--robots and --goals must be at least 1")
    if args.obstacles and args.goals is not None:
        parser().error("--goals is for formations and dense scenes without obstacles")
    out = Path(args.out)
    if args.dense:
        kinds = [k for k in args.dense.split(",") if k]
        unknown = [k for k in kinds if k not in DENSE_KINDS]
        if unknown or args.seeds < 1:
            parser().error(f"unknown dense scenes: {', '.join(unknown)}" if unknown else "--seeds must be at least 1")
        scenes = dense_suite(args, kinds)
        for scenario in scenes:
            scenario.validate()
            save_scenario(scenario, out / f"{scenario.name}.json")
        print(f"gpg-scenarios: wrote {len(scenes)} dense scenes to {out}")
        return 0
    for shape in shapes:
        for distance in distances:
            if args.obstacles:
                scenario = obstacle_scenario(shape, args.robots, distance, args.obstacles, args.seed)
            else:
                scenario = formation_scenario(shape, args.robots, distance, seed=args.seed, goal_count=args.goals)
            if args.shuffle_goals:
                scenario = scenario.with_goals_shuffled(args.seed)
            scenario.validate()
            save_scenario(scenario, out / f"{scenario.name}.json")
    print(f"gpg-scenarios: wrote {len(shapes) * len(distances)} scenarios to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
