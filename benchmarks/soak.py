"""Soak: a long asynchronous run whose goals change every minute; memory and logs watched.

    .venv/bin/python benchmarks/soak.py [--robots 20] [--minutes 20] [--period 60] [--rate 1]

Writes a scenario whose goal list becomes a new formation every PERIOD
simulated seconds (`goal_changes`, cycling through the formation shapes at F1),
runs gpg-swarm on it asynchronously at RATE x real time, samples the resident
memory of every process of the run (the launcher and each child) every 10 s of
wall time, and prints: each goal list's coverage and time against CAPT (from
the bag), each process's resident memory after the first minute and at the
end, and every log line at level ERROR or with a traceback. `make test` does
not run it (it takes MINUTES of wall time at rate 1).
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import use_own_domain  # noqa: E402
from gpg_core.formations import SHAPES, formation_scenario  # noqa: E402
from gpg_core.scenario import save_scenario  # noqa: E402
from gpg_ros.bag_analysis import read_bag  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"
CYCLE = [shape for shape in SHAPES if shape not in ("uniform", "clustered")]


def rss_mib(pid: int) -> float | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    match = re.search(r"VmRSS:\s+(\d+) kB", text)
    return int(match.group(1)) / 1024 if match else None


def descendants(pid: int) -> list[int]:
    children = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return children + [d for c in children for d in descendants(c)]


def command_line(pid: int) -> str:
    try:
        parts = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    text = " ".join(p.decode() for p in parts if p)
    for key in ("gpg_sim_node.sim_node", "--robots"):
        if key in text:
            return "sim_node" if key.startswith("gpg_sim") else "agents " + text.split("--robots ")[1].split()[0]
    return "gpg-swarm (launcher, recorder)"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=20)
    p.add_argument("--minutes", type=float, default=20.0)
    p.add_argument("--period", type=float, default=60.0, help="simulated s between goal lists")
    p.add_argument("--rate", type=float, default=1.0)
    args = p.parse_args()
    use_own_domain()
    duration = args.minutes * 60 * args.rate  # simulated s
    lists = int(duration // args.period)
    first = formation_scenario(CYCLE[0], args.robots, "F2")
    changes = [(k * args.period, formation_scenario(CYCLE[k % len(CYCLE)], args.robots, "F1").goals)
               for k in range(1, lists)]
    with tempfile.TemporaryDirectory() as tmp:
        scenario = save_scenario(replace(first, name=f"soak-{args.robots}", goal_changes=changes),
                                 Path(tmp) / "soak.json")
        bag = Path(tmp) / "soak_bag"
        log = Path(tmp) / "soak.log"
        print(f"{args.robots} robots, {lists} goal lists of {args.period:g} s ({', '.join(CYCLE)} in turn), "
              f"rate {args.rate:g}, {duration:g} s simulated", flush=True)
        with open(log, "w") as out:
            swarm = subprocess.Popen([sys.executable, "-m", "gpg_ros.swarm", "--policy", str(POLICY), "--scenario",
                                      str(scenario), "--bag", str(bag), "--max-time", str(duration), "--rate",
                                      str(args.rate), "--no-plots"], cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
            started, samples = time.monotonic(), {}
            while swarm.poll() is None:
                time.sleep(10.0)
                elapsed = time.monotonic() - started
                for pid in [swarm.pid] + descendants(swarm.pid):
                    value = rss_mib(pid)
                    if value is not None:
                        samples.setdefault(pid, (command_line(pid), []))[1].append((elapsed, value))
        text = log.read_text()
        if swarm.returncode != 0:
            print(f"gpg-swarm exited with {swarm.returncode}:\n{text[-3000:]}")
            return 1
        metrics = read_bag(bag).run.metrics
        print("| goal list | from [s] | coverage | time [s] | CAPT [s] | ratio |")
        print("|---|---|---|---|---|---|")
        for k, row in enumerate(metrics.get("goal_lists", [])):
            print(f"| {k} ({CYCLE[k % len(CYCLE)]}) | {row['t_s']:g} | {row['final_coverage']:.3f} | "
                  f"{row['time_to_cover_all_s']} | {row['capt_makespan_s']} | {row['time_ratio']} |")
        print(f"collisions {metrics['collisions']}, min separation {metrics['min_separation_m']} m")
        print("| process | RSS at 1 min [MiB] | RSS at the end [MiB] | change |")
        print("|---|---|---|---|")
        for name, series in sorted(samples.values()):
            after_minute = [v for t, v in series if t >= 60.0]
            if len(after_minute) >= 2:
                print(f"| {name} | {after_minute[0]:.1f} | {after_minute[-1]:.1f} | "
                      f"{after_minute[-1] / after_minute[0] - 1:+.1%} |")
        errors = [line for line in text.splitlines() if "[ERROR]" in line or "Traceback" in line]
        print(f"log lines at ERROR or with a traceback: {len(errors)}")
        for line in errors[:20]:
            print(f"  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
