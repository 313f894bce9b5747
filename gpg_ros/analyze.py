"""gpg-analyze: a gpg-swarm bag back into the run's metrics and plots.

    gpg-analyze runs/ring.bag [--out DIR]
    gpg-analyze BAG --scenario FILE [--v-max V]   (a bag recorded by anything: only /swarm/poses needed)

Prints the metrics table replayed from the recorded poses (the same
bookkeeping as gpg-eval and the live run) beside the live run's own figures,
the achieved real-time factor, the robots whose commands stopped (dead or cut
off) told apart from an overloaded machine (gpg_ros.fault_report), goals held
by more than one robot at the end, lists the topics with their types and
message counts, and writes the plots
(trajectories, coverage over time, per-robot latency) into DIR (default
`<bag>_plots`).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from gpg_core.cli.errors import reports_user_errors
from gpg_core.evaluation import summary_table
from gpg_core.scenario import load_scenario
from gpg_ros.bag_analysis import BagError, read_bag, write_plots
from gpg_ros.fault_report import fault_lines

COMPARED = ("final_coverage", "time_to_cover_all_s", "collisions", "obstacle_hits", "min_separation_m", "stalled_robots")


def same_figure(a, b) -> bool:
    """Equal, numbers to 1e-6 (times are k dt in both, rounded differently)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=0, abs_tol=1e-6)
    return a == b


@reports_user_errors("gpg-analyze", BagError)
def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpg-analyze", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", metavar="BAG")
    p.add_argument("--out", metavar="DIR", default=None)
    p.add_argument("--scenario", metavar="FILE", default=None,
                   help="the run's scenario file, for a bag without /swarm/scenario (e.g. ros2 bag record of a real "
                        "fleet's /swarm/poses); given, it decides over the bag's own")
    p.add_argument("--v-max", type=float, default=None, metavar="V",
                   help="m/s the robots drive at most, for CAPT's makespan (default: the bag's, else 1.0)")
    args = p.parse_args(argv)
    if args.v_max is not None and not (math.isfinite(args.v_max) and args.v_max > 0):
        raise BagError(f"--v-max {args.v_max:g}: expected a speed > 0 m/s")
    bag_run = read_bag(args.bag, scenario=load_scenario(args.scenario) if args.scenario else None,
                       v_max=args.v_max)
    print(summary_table([bag_run.run.metrics]))
    live = (bag_run.live_status or {}).get("metrics")
    if live:
        same = all(same_figure(live.get(key), bag_run.run.metrics.get(key)) for key in COMPARED)
        print(f"live run: {', '.join(f'{k} {live.get(k)}' for k in COMPARED)} -> "
              f"{'the same' if same else 'DIFFERENT'} from the bag")
    else:
        print("the bag has no final /swarm/status (the run was stopped before it ended)")
    status = bag_run.live_status or {}
    if bag_run.rate_achieved is not None:
        print(f"simulated {bag_run.run.t[-1]:.1f} s at {bag_run.rate_achieved:.2f} x real time (from the poses' "
              f"stamps and receive times)")
    expired = {int(k): v for k, v in status.get("expired_by_robot", {}).items()}
    for line in fault_lines(bag_run.base_levels, expired, status.get("step", 0), bag_run.scenario.num_robots):
        print(line)
    for goal, robots in sorted(bag_run.goals_held_twice().items()):
        print(f"goal {goal} held by robots {robots} at the end")
    for topic in sorted(bag_run.topic_types):
        if bag_run.message_counts[topic]:
            print(f"  {topic}  {bag_run.topic_types[topic]}  {bag_run.message_counts[topic]}")
    written = write_plots(bag_run, Path(args.out) if args.out else Path(f"{args.bag}_plots"))
    print(f"plots: {', '.join(str(w) for w in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
