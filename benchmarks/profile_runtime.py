"""Where a gpg-swarm run spends its CPU: py-spy samples of every agent process and of the simulator.

    make .venv/.profile   # once: py-spy, the project's `profile` extra
    .venv/bin/python benchmarks/profile_runtime.py [--robots 100] [--sim-time 10] [--policy DIR] [--out DIR]
        [--real-time RATE]

Runs the ring formation at F2 in lockstep (or, with --real-time, in real time at RATE) (real DDS, bag recorded, as
benchmarks/ros_runtime.py does) and, while it runs, records each agent-host
process, the simulator node and gpg-swarm itself (the bag recorder) with py-spy (sampling at --rate Hz, idle threads
left out, so a sample is CPU work or a blocking call). Each sample is charged to
the innermost frame in this project's code (gpg_core, gpg_ros, gpg_msgs_py,
gpg_sim_node; "outside the project" when there is none: rclpy's executor, DDS,
the interpreter; a module's body: start-up) and the table lists, per process kind,
the functions with the largest share of samples, with their module; --out keeps py-spy's raw stacks
(flamegraph.pl or speedscope read them). The run's simulated-to-wall ratio is
printed beside it (py-spy's sampling slows the processes a little).
"""
from __future__ import annotations

import argparse
import collections
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.scenario import save_scenario  # noqa: E402

PROJECT = ("gpg_core/", "gpg_ros/", "gpg_msgs_py/", "gpg_sim_node/")
KINDS = {"gpg_ros.agent_host": "agents", "gpg_ros.robot_agent": "agents", "gpg_sim_node": "simulator"}
FRAME = re.compile(r"^(?P<name>.*) \((?P<path>[^()]*):(?P<line>\d+)\)$")


def charged_frame(stack: str) -> str:
    """The innermost frame of `stack` (py-spy raw: frames joined by ';', outermost first) in this project's code,
    as 'module.py: function'; 'outside the project' when no frame is, 'start-up (imports)' for a module's body."""
    for frame in reversed(stack.split(";")):
        match = FRAME.match(frame.strip())
        if match is None:
            continue
        path = match["path"].replace("\\", "/")
        for package in PROJECT:
            if package in path:
                if match["name"] == "<module>":
                    return "start-up (imports)"
                return f"{package}{path.split(package, 1)[1]}: {match['name']}"
    return "outside the project"


def read_raw(path: Path) -> collections.Counter:
    """py-spy raw output -> samples per charged frame."""
    counts: collections.Counter = collections.Counter()
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if stack and count.isdigit():
            counts[charged_frame(stack)] += int(count)
    return counts


def run_processes(parent: int) -> dict[int, str]:
    """{pid: kind} of the agent hosts and the simulator among the descendants of `parent`."""
    children: dict[int, list[int]] = collections.defaultdict(list)
    commands: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            commands[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        children[int(fields[1])].append(int(entry.name))
    found, todo = {}, [parent]
    while todo:
        pid = todo.pop()
        for child in children.get(pid, []):
            todo.append(child)
            kind = next((k for marker, k in KINDS.items() if marker in commands.get(child, "")), None)
            if kind:
                found[child] = kind
    return found


def own_domain_id(low: int = 120, high: int = 200) -> str:
    """This run's own DDS domain id: GPG_BENCH_DOMAIN, else a random id in [low, high] (two runs on one domain
    silently merge)."""
    return os.environ.get("GPG_BENCH_DOMAIN", str(random.randint(low, high)))


def run_environment(low: int = 120, high: int = 200) -> dict:
    """os.environ with this run's own DDS domain (own_domain_id) and localhost discovery, for the gpg-swarm (or
    node) processes a script starts."""
    return dict(os.environ, ROS_DOMAIN_ID=own_domain_id(low, high), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def use_own_domain(low: int = 200, high: int = 230, localhost: bool = True) -> str:
    """Put this run's own DDS domain (own_domain_id) into this process's environment, which the processes it
    starts inherit, with localhost discovery unless `localhost` is False (lab hosts: network namespaces);
    returns the id."""
    os.environ["ROS_DOMAIN_ID"] = own_domain_id(low, high)
    if localhost:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return os.environ["ROS_DOMAIN_ID"]


def real_time_flags(rate: float, hosts: int = 0) -> list[str]:
    """gpg-swarm's flags for a real-time run at `rate` simulated s per wall s, on `hosts` lab hosts when > 0."""
    return ["--rate", str(rate)] + (["--hosts", str(hosts)] if hosts else [])


def real_time_label(rate: float, hosts: int = 0) -> str:
    """How the benchmarks name such a run in their titles."""
    return f"real time at rate {rate:g}" + (f" on {hosts} lab hosts" if hosts else "")


def start_ring(robots: int, sim_time: float, policy: str, folder: Path,
               rate: float | None = None, hosts: int = 0, extra: tuple = ()) -> tuple[subprocess.Popen, Path]:
    """gpg-swarm started on the ring at F2 of `robots` in lockstep (or, with `rate`, in real time at that many
    simulated s per wall s, on `hosts` lab hosts when > 0) for `sim_time` simulated s (no plots, quiet; stdout
    and stderr piped together; `extra`: more of its flags): the process and its bag folder, both in `folder`."""
    scenario = save_scenario(formation_scenario("ring", robots, "F2"), folder / "ring.json")
    bag = folder / "bag"
    timing = ["--lockstep"] if rate is None else real_time_flags(rate, hosts)
    swarm = subprocess.Popen([sys.executable, "-m", "gpg_ros.swarm", "--policy", policy, "--scenario", str(scenario),
                              "--bag", str(bag), *timing, "--max-time", str(sim_time), "--no-plots", "--quiet",
                              *extra],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return swarm, bag


def run_ratio(log: str) -> str:
    """The simulated-to-wall ratio gpg-swarm printed in `log` ('?' when it printed none)."""
    ratio = re.search(r"ratio ([0-9.]+)\)", log)
    return ratio.group(1) if ratio else "?"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--sim-time", type=float, default=10.0, help="simulated seconds (default 10: 100 steps)")
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"))
    p.add_argument("--rate", type=int, default=50, help="py-spy samples per second per process")
    p.add_argument("--top", type=int, default=15, help="functions listed per process kind")
    p.add_argument("--real-time", type=float, default=None, metavar="RATE",
                   help="run in real time at RATE simulated s per wall s (default: lockstep)")
    p.add_argument("--out", default="", help="keep py-spy's raw stacks here (default: a temporary folder)")
    args = p.parse_args()
    spy = Path(sys.executable).with_name("py-spy")
    if not spy.exists():
        p.error(f"{spy} not found: install the profile extra first (make .venv/.profile)")
    use_own_domain()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        out.mkdir(parents=True, exist_ok=True)
        swarm, _ = start_ring(args.robots, args.sim_time, args.policy, Path(tmp), rate=args.real_time)
        spies, watched = [], set()

        def record(pid: int, kind: str) -> None:
            raw = out / f"{kind}_{pid}.txt"
            spies.append((kind, raw, subprocess.Popen(
                [str(spy), "record", "--pid", str(pid), "--rate", str(args.rate), "--format", "raw", "--nonblocking",
                 "-o", str(raw)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)))

        record(swarm.pid, "launcher")  # gpg-swarm itself: the bag recorder, the status listener
        deadline = time.monotonic() + 120
        while swarm.poll() is None and time.monotonic() < deadline:
            for pid, kind in run_processes(swarm.pid).items():
                if pid not in watched:
                    watched.add(pid)
                    record(pid, kind)
            if len(watched) >= 2 and any(kind == "simulator" for kind, _, _ in spies):
                break
            time.sleep(0.2)
        log, _ = swarm.communicate(timeout=3600)
        for _, _, spy_process in spies:
            try:
                spy_process.wait(timeout=30)  # py-spy writes its file when the process it records exits
            except subprocess.TimeoutExpired:
                spy_process.terminate()
        timing = "lockstep" if args.real_time is None else real_time_label(args.real_time, 0)
        print(f"{timing} ring at F2, N = {args.robots}, {args.sim_time:g} s simulated, policy "
              f"{Path(args.policy).name}: sim/wall {run_ratio(log)} (under py-spy at {args.rate} Hz)")
        for kind in ("agents", "simulator", "launcher"):
            counts = collections.Counter()
            for spy_kind, raw, _ in spies:
                if spy_kind == kind and raw.exists():
                    counts.update(read_raw(raw))
            total = sum(counts.values())
            print(f"\n{kind}: {total} samples ({len([s for s in spies if s[0] == kind])} processes)")
            print("| share | function |\n|---|---|")
            for frame, count in counts.most_common(args.top):
                print(f"| {100 * count / max(total, 1):.1f} % | {frame} |")
        if args.out:
            print(f"\nraw stacks: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
