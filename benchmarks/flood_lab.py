"""Random messages and floods on one robot's feature topic during a real-time run, against the same run without.

    .venv/bin/python benchmarks/flood_lab.py [--robots 30] [--random 200] [--flood 5000] [--from 4] [--for 20]

Runs `gpg-swarm --rate 1` on the ring at F2 four times, one after the other:
without an intruder; with `--intruder features:T0:T1:RANDOM` (random, mutated and
well-formed messages on robot 0's feature topic, no fleet key); with the
`FLOOD`-a-second flood, no key; and with the flood against a keyed fleet. For
each it prints coverage, collisions, the time to cover against CAPT and against
the run without an intruder, agents whose process exited and tracebacks, what
the intruder sent and the agents refused, and the agents' WARN lines about the
flood: in all, and the most for one agent, sender and text in any LOG_WINDOW_S
window (robot_agent logs one per cause and sender every LOG_EVERY_S).
"""
from __future__ import annotations

import argparse
import collections
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.intruder_lab import scratch_fleet, swarm_run  # noqa: E402
from benchmarks.profile_runtime import run_environment  # noqa: E402

LOG_WINDOW_S = 5.0
FLOOD_LINE = re.compile(r"\[WARN\] \[(\d+\.\d+)\] \[robot_(\d+)\.robot_agent\]: (rejected|refused) (.*?) on "
                        r"robot_(\d+)'s topic: (.*)")


def flood_lines(lines: list[str]) -> tuple[int, int]:
    """(the agents' WARN lines about robot messages rejected or refused, the most of them for one agent, cause
    and sender within any LOG_WINDOW_S of wall time)."""
    by_key = collections.defaultdict(list)
    for line in lines:
        match = FLOOD_LINE.search(line)
        if match:
            stamp, agent, verdict, _, sender, text = match.groups()
            cause = re.sub(r"[-+]?\d[\d.e+-]*", "#", text.rsplit(" (", 1)[0])  # as robot_agent._problem
            by_key[agent, verdict, cause, sender].append(float(stamp))
    most = 0
    for stamps in by_key.values():
        stamps.sort()
        most = max(most, max(sum(1 for t in stamps if s <= t < s + LOG_WINDOW_S) for s in stamps))
    return sum(len(stamps) for stamps in by_key.values()), most


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=30)
    p.add_argument("--random", type=float, default=200.0, help="messages a second of the random intruder")
    p.add_argument("--flood", type=float, default=5000.0, help="messages a second of the flood")
    p.add_argument("--from", dest="start", type=float, default=4.0)
    p.add_argument("--for", dest="span", type=float, default=20.0)
    p.add_argument("--max-time", type=float, default=60.0)
    args = p.parse_args()
    env = run_environment()
    span = f"{args.start:g}:{args.start + args.span:g}"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scenario, key = scratch_fleet(tmp, args.robots)
        cases = [("no intruder", []),
                 (f"random {args.random:g}/s, open", ["--intruder", f"features:{span}:{args.random:g}"]),
                 (f"flood {args.flood:g}/s, open", ["--intruder", f"features:{span}:{args.flood:g}"]),
                 (f"flood {args.flood:g}/s, keyed", ["--intruder", f"features:{span}:{args.flood:g}", "--fleet-key",
                                                     str(key)])]
        print(f"ring at F2, {args.robots} robots, real time at rate 1, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}; intruder "
              f"on robot 0's feature topic from {args.start:g} s for {args.span:g} s")
        print("| case | exit | coverage | collisions | time [s] | x CAPT | x no intruder | agents exited, tracebacks "
              f"| WARN lines | most per text, sender, {LOG_WINDOW_S:g} s |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        details, baseline = [], None
        for n, (name, extra) in enumerate(cases):
            run = swarm_run(scenario, tmp / f"bag_{n}", 1.0, args.max_time, extra, env)
            time_s = run.row.get("time [s]", "-")
            if baseline is None and time_s not in ("-", ""):
                baseline = float(time_s)
            against = f"{float(time_s) / baseline:.2f}" if baseline and time_s not in ("-", "") else "-"
            lines, most = flood_lines(run.lines)
            exited = sum("its agent process exited" in line for line in run.lines)
            tracebacks = sum(line.startswith("Traceback") for line in run.lines)
            print(f"| {name} | {run.returncode} | {run.row.get('coverage', '-')} | {run.row.get('collisions', '-')} | "
                  f"{time_s} | {run.row.get('ratio', '-')} | {against} | {exited}, {tracebacks} | {lines} | {most} |")
            details.append((name, run.shown))
        for name, shown in details:
            print(f"{name}:\n" + "\n".join(f"  {line}" for line in shown if not line.startswith("|")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
