"""gpg-demo: the offline demo: the shipped policy on paper-like formations against CAPT.

    gpg-demo --out runs/demo [--robots 100] [--policy policies/single_integrator]

Generates the formations (ring and chevron at F1, F2, F3), evaluates the
policy with the safety filter, prints the table and writes the plots
(OUT/time_to_goals.png, OUT/coverage.png, OUT/<scenario>/trajectory.png).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gpg_core.cli import eval as eval_cli
from gpg_core.cli.errors import reports_user_errors
from gpg_core.formations import FORMATION_GAPS, formation_scenario
from gpg_core.scenario import save_scenario

SHIPPED_POLICY = Path(__file__).resolve().parents[2] / "policies" / "single_integrator"


@reports_user_errors("gpg-demo")
def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpg-demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/demo", metavar="DIR")
    p.add_argument("--robots", type=int, default=100, metavar="N")
    p.add_argument("--policy", default=str(SHIPPED_POLICY), metavar="DIR")
    p.add_argument("--shapes", default="ring,chevron")
    args = p.parse_args(argv)
    out = Path(args.out)
    files = []
    for shape in args.shapes.split(","):
        for distance in FORMATION_GAPS:
            scenario = formation_scenario(shape, args.robots, distance)
            files.append(str(save_scenario(scenario, out / "scenarios" / f"{scenario.name}.json")))
    return eval_cli.main(["--policy", args.policy, "--scenario", *files, "--out", str(out)])


if __name__ == "__main__":
    sys.exit(main())
