"""ROS 2 runtime figures, measured side by side in one run on this machine.

    .venv/bin/python benchmarks/ros_runtime.py [--sizes 10,30,100] [--sim-time 10] [--repeats 1]
        [--policies policies/single_integrator,policies/single_integrator_delayed]

Prints, for each swarm size N and each policy (a ring formation at F2, lockstep
gpg-swarm, real DDS, bag recorded; the policies one after the other at each N):
  - simulated-to-wall time ratio and steps per second of wall time,
  - per-step latency of the agents (pose arrival -> command: observation,
    exchange rounds, filter, shield), median and 90th percentile over robots
    and steps, from the diagnostics in the bag;
then the floor: the round trip of one 18-float feature message between two
processes over DDS (median of 200 pings), and the resident memory and
start-up time of one `robot_agent` process (medians of 3 starts).
The run uses a DDS domain of its own with localhost discovery.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import use_own_domain  # noqa: E402
from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.scenario import save_scenario  # noqa: E402

POLICY = ROOT / "policies" / "single_integrator"

ECHO = """
import rclpy, sys
from std_msgs.msg import Float64MultiArray
from gpg_msgs_py import topics
rclpy.init()
node = rclpy.create_node("echo")
pub = node.create_publisher(Float64MultiArray, "/bench/pong", topics.STATE)
node.create_subscription(Float64MultiArray, "/bench/ping", lambda m: pub.publish(m), topics.STATE)
print("ready", flush=True)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def swarm_figures(n: int, sim_time: float, workdir: Path, run: int = 0, policy: Path = POLICY) -> dict:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    scenario = save_scenario(formation_scenario("ring", n, "F2"), workdir / f"ring{n}.json")
    bag = workdir / f"ring{n}_{policy.name}_run{run}_bag"
    result = subprocess.run([sys.executable, "-m", "gpg_ros.swarm", "--policy", str(policy), "--scenario", str(scenario),
                             "--bag", str(bag), "--lockstep", "--max-time", str(sim_time), "--quiet", "--no-plots"],
                            capture_output=True, text=True, cwd=ROOT, timeout=3600)
    if result.returncode != 0:
        raise RuntimeError(f"gpg-swarm failed at N = {n}:\n{result.stderr[-2000:]}")
    typestore = get_typestore(Stores.ROS2_JAZZY)
    latencies, status = [], None
    with Reader(bag) as reader:
        wanted = [c for c in reader.connections if c.topic.endswith("/gpg/diagnostics") or c.topic == "/swarm/status"]
        for connection, _, raw in reader.messages(connections=wanted):
            text = json.loads(typestore.deserialize_cdr(raw, connection.msgtype).data)
            if connection.topic == "/swarm/status":
                status = text
            else:
                latencies.append(text["latency_s"])
    wall = status["wall_time_s"]
    return {"N": n, "steps": status["step"], "sim_s": status["sim_time_s"], "wall_s": wall,
            "ratio": status["sim_time_s"] / wall, "steps_per_s": status["step"] / wall, "latencies": latencies}


def median_figures(runs: list[dict]) -> dict:
    """Median ratio and step rate over the runs; latency percentiles over all their steps."""
    latencies = [value for f in runs for value in f["latencies"]]
    return {"steps": runs[0]["steps"], "ratio": statistics.median(f["ratio"] for f in runs),
            "steps_per_s": statistics.median(f["steps_per_s"] for f in runs),
            "latency_median_ms": 1e3 * float(np.median(latencies)),
            "latency_p90_ms": 1e3 * float(np.percentile(latencies, 90))}


def dds_round_trip(pings: int = 200) -> float:
    """Median round trip (ms) of an 18-float Float64MultiArray between two processes."""
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from gpg_msgs_py import topics

    echo = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    echo.stdout.readline()
    rclpy.init()
    node = rclpy.create_node("ping")
    arrived = []
    pub = node.create_publisher(Float64MultiArray, "/bench/ping", topics.STATE)
    node.create_subscription(Float64MultiArray, "/bench/pong", lambda m: arrived.append(time.perf_counter()), topics.STATE)
    try:
        deadline = time.monotonic() + 30
        while (pub.get_subscription_count() == 0 or node.count_publishers("/bench/pong") == 0) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        trips = []
        message = Float64MultiArray(data=[0.5] * 18)
        for _ in range(pings):
            arrived.clear()
            sent = time.perf_counter()
            pub.publish(message)
            while not arrived and time.perf_counter() - sent < 1.0:
                rclpy.spin_once(node, timeout_sec=0.001)
            if arrived:
                trips.append(arrived[0] - sent)
        return 1e3 * statistics.median(trips)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        echo.send_signal(2)
        echo.wait()


def agent_start_and_memory(repeats: int = 3) -> tuple[float, float]:
    """Median start-up time (s, process start -> node constructed) and resident memory (MiB) of robot_agent."""
    starts, memories = [], []
    for _ in range(repeats):
        began = time.perf_counter()
        agent = subprocess.Popen([sys.executable, "-m", "gpg_ros.robot_agent", "--ros-args", "-r", "__ns:=/robot_0",
                                  "-p", f"policy:={POLICY}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                 text=True, cwd=ROOT)
        for line in agent.stdout:
            if "exchange rounds per step" in line:
                starts.append(time.perf_counter() - began)
                break
        time.sleep(1.0)
        status = Path(f"/proc/{agent.pid}/status").read_text()
        memories.append(int(re.search(r"VmRSS:\s+(\d+) kB", status).group(1)) / 1024)
        agent.send_signal(2)
        agent.wait(timeout=15)
    return statistics.median(starts), statistics.median(memories)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="10,30,100")
    p.add_argument("--sim-time", type=float, default=10.0, help="simulated seconds per run (default 10: 100 steps)")
    p.add_argument("--repeats", type=int, default=1, help="runs per N; the table shows medians")
    p.add_argument("--policies", default=str(POLICY), help="comma list of policy folders, run side by side at each N")
    args = p.parse_args()
    policies = [Path(v) for v in args.policies.split(",")]
    use_own_domain()
    print(f"DDS domain {os.environ['ROS_DOMAIN_ID']}, localhost discovery; lockstep gpg-swarm, ring at F2, "
          f"{args.sim_time:g} s simulated, median of {args.repeats} run(s) per N and policy")
    print("| N | policy | exchange | steps | sim/wall | steps/s | agent step latency median [ms] | p90 [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.sizes.split(",")):
            for policy in policies:
                exchange = json.loads((policy / "policy.json").read_text())["filter"].get("exchange", "exact")
                f = median_figures([swarm_figures(n, args.sim_time, Path(tmp), run, policy)
                                    for run in range(args.repeats)])
                print(f"| {n} | {policy.name} | {exchange} | {f['steps']} | {f['ratio']:.2f} | {f['steps_per_s']:.1f} | "
                      f"{f['latency_median_ms']:.1f} | {f['latency_p90_ms']:.1f} |", flush=True)
    print(f"one-hop DDS round trip (two processes, 18 floats, median of 200): {dds_round_trip():.2f} ms")
    start, memory = agent_start_and_memory()
    print(f"robot_agent: start-up {start:.2f} s (process start -> node ready), resident memory {memory:.0f} MiB "
          f"(medians of 3)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
