"""Where a gpg-swarm run's CPU goes, by process and thread, per step: DDS's own threads included.

    .venv/bin/python benchmarks/cpu_by_thread.py [--robots 100] [--sim-time 20] [--policy DIR]
        [--rate R [--hosts H]] [--fleet-key]

Runs the ring formation at F2 in lockstep (or, with --rate, in real time at R
simulated s per wall s, on H lab hosts with --hosts) (real DDS, bag recorded, as
benchmarks/ros_runtime.py does) and reads the CPU time of every thread of the
agent hosts, the simulator and gpg-swarm itself (the bag recorder) from
/proc/<pid>/task/<tid>/stat once a second. py-spy (benchmarks/profile_runtime.py)
sees only the Python threads; Fast DDS receives on threads of its own
(`dds.shm.*` for shared memory, `dds.udp.*`, `dds.ev.*` for its timed events),
whose CPU is counted here. With --fleet-key the fleet is keyed (a fresh key
file): every robot message signed and checked. The window is the run's steady part: from the first
third of its steps to the last (the first steps hold the settle rounds), the
steps counted from the bag's /swarm/poses (written at arrival, wall time).

Printed per process kind and thread name (digits dropped): cores used, CPU ms per
control step, and us per robot-step (that / N); and the assignment's share of the
agents' Python threads, which each agent measures of itself (robot_agent's
assignment_cpu_s in its step diagnostics, gpg_core.cpu_meter). On 2 cores a simulated-to-wall
ratio of 1.0 at dt = 0.1 s leaves 2 x 100 ms of CPU per step in all: 2000 us per
robot-step at N = 100.
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import (real_time_label, run_processes, run_ratio, start_ring,  # noqa: E402
                                        use_own_domain)
from gpg_ros.bag_analysis import read_bag  # noqa: E402

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")  # /proc's time unit, per s


def thread_times(processes: dict[int, str]) -> dict[tuple[str, int, int, str], float]:
    """{(kind, pid, tid, thread name): CPU s so far (user + system)} of every thread of `processes` {pid: kind}."""
    times = {}
    for pid, kind in processes.items():
        try:
            tids = os.listdir(f"/proc/{pid}/task")
        except OSError:
            continue
        for tid in tids:
            try:
                stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
            except OSError:
                continue
            name = stat[stat.index("(") + 1:stat.rindex(")")]
            fields = stat[stat.rindex(")") + 2:].split()
            times[(kind, pid, int(tid), name)] = (int(fields[11]) + int(fields[12])) / CLOCK_TICKS
    return times


def pose_arrivals(bag: Path) -> list[float]:
    """Wall s at which the recorder wrote each /swarm/poses message (one per step in lockstep)."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == "/swarm/poses"]
        return [stamp / 1e9 for _, stamp, _ in reader.messages(connections=connections)]


def assignment_seconds(assignment_cpu: dict[int, list[tuple[float, float]]], start: float, end: float) -> float:
    """CPU s the agents spent in their assignments between wall times start and end (s): per robot, its
    cumulative figure at its last diagnostics before `end` less that at its last before `start` (0 before any)."""
    total = 0.0
    for samples in assignment_cpu.values():
        before_start = [cpu for wall, cpu in samples if wall <= start]
        before_end = [cpu for wall, cpu in samples if wall <= end]
        if before_end:
            total += before_end[-1] - (before_start[-1] if before_start else 0.0)
    return total


def nearest(snapshots: list[tuple[float, dict]], moment: float) -> tuple[float, dict]:
    """The (wall s, thread_times) snapshot taken closest to `moment`."""
    return min(snapshots, key=lambda snapshot: abs(snapshot[0] - moment))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--sim-time", type=float, default=20.0, help="simulated seconds (default 20: 200 steps)")
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator_delayed"))
    p.add_argument("--rate", type=float, default=None, help="real time at this many simulated s per wall s "
                   "(default: lockstep)")
    p.add_argument("--hosts", type=int, default=0, help="with --rate: the agents on this many lab hosts")
    p.add_argument("--fleet-key", action="store_true", help="a keyed fleet (gpg-swarm --fleet-key, a fresh key)")
    args = p.parse_args()
    if args.hosts and args.rate is None:
        p.error("--hosts needs --rate (lab hosts run in real time)")
    use_own_domain()
    with tempfile.TemporaryDirectory() as tmp:
        keyed = ()
        if args.fleet_key:
            key = Path(tmp) / "fleet.key"
            key.write_bytes(os.urandom(32).hex().encode())
            key.chmod(0o600)
            keyed = ("--fleet-key", str(key))
        swarm, bag = start_ring(args.robots, args.sim_time, args.policy, Path(tmp), args.rate, args.hosts, keyed)
        snapshots: list[tuple[float, dict]] = []
        while swarm.poll() is None:
            processes = {swarm.pid: "launcher"} | run_processes(swarm.pid)
            snapshots.append((time.time(), thread_times(processes)))
            time.sleep(1.0)
        log = swarm.stdout.read()
        if swarm.returncode != 0 or not bag.exists():
            print(log[-2000:], file=sys.stderr)
            return 1
        arrivals = pose_arrivals(bag)
        assignment_cpu = read_bag(bag).assignment_cpu
    if len(arrivals) < 30:
        print(f"only {len(arrivals)} steps recorded: run longer (--sim-time)", file=sys.stderr)
        return 1
    start, end = nearest(snapshots, arrivals[len(arrivals) // 3]), nearest(snapshots, arrivals[-1])
    steps = sum(1 for t in arrivals if start[0] <= t < end[0])
    seconds = end[0] - start[0]
    used: collections.Counter = collections.Counter()
    for key, cpu in end[1].items():
        if key in start[1]:
            kind, _, _, name = key
            used[(kind, re.sub(r"[\d.]+$", "", name) or name)] += cpu - start[1][key]
    timing = "lockstep" if args.rate is None else real_time_label(args.rate, args.hosts)
    pace = f"sim/wall {run_ratio(log)} over the run" if args.rate is None else f"rate {args.rate:g}"
    print(f"{timing} ring at F2, N = {args.robots}, policy {Path(args.policy).name}"
          f"{', keyed' if args.fleet_key else ''}: {pace}; window "
          f"{seconds:.0f} s of wall time, {steps} steps ({steps / seconds:.1f} steps/s)")
    print("| process | thread | cores | CPU ms / step | us / robot-step |\n|---|---|---|---|---|")
    for (kind, name), cpu in sorted(used.items(), key=lambda item: -item[1]):
        if cpu / seconds >= 0.005:
            print(f"| {kind} | {name} | {cpu / seconds:.2f} | {1e3 * cpu / steps:.1f} | "
                  f"{1e6 * cpu / steps / args.robots:.0f} |")
    assignment = assignment_seconds(assignment_cpu, start[0], end[0])
    print(f"| agents | python: of it the assignment | {assignment / seconds:.2f} | {1e3 * assignment / steps:.1f} | "
          f"{1e6 * assignment / steps / args.robots:.0f} |")
    total = sum(used.values())
    print(f"| **all** | | **{total / seconds:.2f}** | **{1e3 * total / steps:.1f}** | "
          f"**{1e6 * total / steps / args.robots:.0f}** |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
