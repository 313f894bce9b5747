"""The runtime in the network laboratory: coverage, time, collisions and traffic against faults.

    sudo .venv/bin/python benchmarks/network_lab.py [--robots 30] [--rate 0.5] [--hosts 3] [--suite table,faults]

`table`: a ring of ROBOTS at F2 over HOSTS agent hosts at RATE x real time,
against kernel loss 0 / 0.1 / 0.3 / 0.5 (no delay) and receive delay 0.03 +- 0.02
/ 0.1 s (no loss), plus loss 0.1 with delay 0.03 +- 0.02.
`faults`: host 2 cut off from 5 to 10 s; each host's link capped at
--bandwidth Mbit/s; 3 agents killed at 4 s; the e-stop from 3 to 6 s.
Each row is one gpg-swarm run, scored from its bag: coverage, time to cover
all goals against CAPT, colliding pairs, rounds short of a neighbour (share of
all rounds), expired commands (share of robot-steps), feature messages and
bytes per robot per simulated second as they crossed the network (repeats
included), and for the faults what they should show (cut-off robots' speed
during the cut, robots' speed under the e-stop). Needs root (namespaces).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import use_own_domain  # noqa: E402
from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.scenario import save_scenario  # noqa: E402
from gpg_ros.bag_analysis import read_bag  # noqa: E402
from gpg_ros.fault_plan import host_of_robot  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"


def traffic_and_rounds(bag: Path) -> dict:
    """Feature messages and bytes per robot per simulated s; rounds short of a neighbour; expired share."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    messages = size = 0
    last = {}
    status = None
    with Reader(bag) as reader:
        features = [c for c in reader.connections if c.topic.endswith("/gpg/features")]
        for _, _, raw in reader.messages(connections=features):
            messages += 1
            size += len(raw)
        wanted = [c for c in reader.connections if c.topic.endswith("/gpg/diagnostics") or c.topic == "/swarm/status"]
        for connection, _, raw in reader.messages(connections=wanted):
            data = json.loads(typestore.deserialize_cdr(raw, connection.msgtype).data)
            if connection.topic == "/swarm/status":
                if status is None or not status.get("done"):  # the final status, whatever came after it
                    status = data
            elif data["step"] >= last.get(data["robot"], {}).get("step", -1):
                last[data["robot"]] = data
    if not status or "metrics" not in status:
        raise RuntimeError(f"{bag}: no final /swarm/status in the bag")
    robots, sim = status["metrics"]["robots"], status["sim_time_s"]
    rounds = sum(d["rounds"] * (d["step"] + 1) for d in last.values())
    return {"msgs_per_robot_s": messages / robots / sim, "bytes_per_robot_s": size / robots / sim,
            "hops_late_share": sum(d["hops_late"] for d in last.values()) / max(1, rounds),
            "expired_share": status.get("commands_expired", 0) / max(1, status["step"] * robots),
            "rate_achieved": status.get("rate_achieved")}


def speeds(bag_run, robots: list[int], t0: float, t1: float) -> float:
    """Largest speed (m/s) of `robots` between t0 and t1 s, from the recorded poses."""
    run = bag_run.run
    dt = float(run.t[1] - run.t[0])
    velocity = np.linalg.norm(np.diff(run.positions, axis=0), axis=-1) / dt  # [T-1, N]
    steps = [k for k in range(len(velocity)) if t0 <= run.t[k] and run.t[k + 1] <= t1]
    return float(velocity[np.ix_(steps, robots)].max()) if steps else float("nan")


def run_swarm(name: str, flags: list[str], args, scenario: Path, workdir: Path) -> tuple[dict, object]:
    bag = workdir / f"{name}_bag"
    command = [sys.executable, "-m", "gpg_ros.swarm", "--policy", str(POLICY), "--scenario", str(scenario),
               "--bag", str(bag), "--max-time", str(args.max_time), "--rate", str(args.rate), "--hosts",
               str(args.hosts), "--quiet", "--no-plots", *flags]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=3600)
    if result.returncode != 0:
        raise RuntimeError(f"{name}: gpg-swarm failed:\n{result.stderr[-2000:]}")
    bag_run = read_bag(bag)
    figures = dict(bag_run.run.metrics, **traffic_and_rounds(bag))
    figures["goals_held_twice"] = len(bag_run.goals_held_twice())
    return figures, bag_run


def row(name: str, f: dict, extra: str = "") -> str:
    ratio = "-" if f["time_ratio"] is None else f"{f['time_ratio']:.2f}"
    return (f"| {name} | {f['final_coverage']:.3f} | {ratio} | {f['collisions']} | {f['hops_late_share']:.1%} | "
            f"{f['expired_share']:.1%} | {f['msgs_per_robot_s']:.0f} | {f['bytes_per_robot_s'] / 1e3:.1f} | "
            f"{f['rate_achieved']:.2f} | {extra} |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=30)
    p.add_argument("--rate", type=float, default=0.5)
    p.add_argument("--hosts", type=int, default=3)
    p.add_argument("--max-time", type=float, default=40.0)
    p.add_argument("--bandwidth", type=float, default=1.0, help="Mbit/s per host link in the bandwidth run")
    p.add_argument("--suite", default="table,faults")
    p.add_argument("--only", default=None, help="comma-separated rows to run (default all): table rows by name "
                                                 "('loss 0.3'), fault rows as partition, bandwidth, kill, estop")
    args = p.parse_args()
    use_own_domain(localhost=False)  # lab hosts: network namespaces
    suites = args.suite.split(",")
    print(f"ring of {args.robots} at F2, {args.hosts} agent hosts + host 0 (simulator, recorder), rate {args.rate:g}, "
          f"policy {POLICY.name}, {args.max_time:g} s simulated at most; one run per row")
    print("| run | coverage | time / CAPT | collisions | rounds late | expired | msgs/robot/s | kB/robot/s | "
          "rate | fault check |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    only = set(args.only.split(",")) if args.only else None
    wanted = lambda name: only is None or name in only  # noqa: E731  (a row of --only, or all)
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        scenario = save_scenario(formation_scenario("ring", args.robots, "F2"), workdir / "ring.json")
        if "table" in suites:
            for name, flags in (("loss 0", []), ("loss 0.1", ["--loss", "0.1"]), ("loss 0.3", ["--loss", "0.3"]),
                                ("loss 0.5", ["--loss", "0.5"]), ("delay 0.03 +- 0.02", ["--delay", "0.03:0.02"]),
                                ("delay 0.1", ["--delay", "0.1"]),
                                ("loss 0.1, delay 0.03 +- 0.02", ["--loss", "0.1", "--delay", "0.03:0.02"])):
                if not wanted(name):
                    continue
                figures, _ = run_swarm(name.replace(" ", "_").replace(",", ""), flags, args, scenario, workdir)
                print(row(name, figures, f"goals held twice: {figures['goals_held_twice']}"), flush=True)
        if "faults" in suites:
            cut = [r for r in range(args.robots) if host_of_robot(r, args.robots, args.hosts) == 2]
            if wanted("partition"):
                figures, bag_run = run_swarm("partition", ["--partition", "2:5:10"], args, scenario, workdir)
                print(row("host 2 cut off 5-10 s", figures,
                          f"cut-off robots' top speed 5.4-10 s: {speeds(bag_run, cut, 5.4, 10.0):.3f} m/s"), flush=True)
            if wanted("bandwidth"):
                figures, _ = run_swarm("bandwidth", ["--bandwidth", str(args.bandwidth)], args, scenario, workdir)
                print(row(f"{args.bandwidth:g} Mbit/s per host", figures), flush=True)
            killed = [3, args.robots // 2, args.robots - 2]
            if wanted("kill"):
                figures, bag_run = run_swarm("kill", [f for r in killed for f in ("--kill", f"{r}:4")], args,
                                             scenario, workdir)
                live = [r for r in range(args.robots) if r not in killed]
                print(row(f"robots {killed} killed at 4 s", figures,
                          f"killed robots' top speed after 4.4 s: {speeds(bag_run, killed, 4.4, 1e9):.3f} m/s; "
                          f"live robots on goals: {sum(1 for r in live if bag_run.final_goals.get(r, -1) >= 0)}"),
                      flush=True)
            if wanted("estop"):
                figures, bag_run = run_swarm("estop", ["--estop", "3:6"], args, scenario, workdir)
                print(row("e-stop 3-6 s", figures,
                          f"top speed 3.1-6 s: {speeds(bag_run, list(range(args.robots)), 3.1, 6.0):.3f} m/s"),
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
