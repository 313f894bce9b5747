"""gpg-swarm: run a scenario over real DDS with one robot_agent node per robot, record a bag.

    gpg-swarm --policy policies/single_integrator --scenario scenarios/n100/F1-ring-100.json --bag runs/ring.bag --lockstep

Starts the simulator node and N robot_agent nodes (in processes of
`--robots-per-process` nodes each, or one process per robot with
`--process-per-robot`), records every topic of the run into a rosbag2 MCAP
bag, waits until the simulator reports the run done (`--max-time`, or every
goal covered for 2 s), prints the metrics and writes the plots (trajectories,
coverage, per-robot latency) into `<bag>_plots/` beside the bag. Ctrl-C or
SIGTERM stops the run and still closes the bag.

Every child process inherits the environment, so ROS_DOMAIN_ID and
ROS_AUTOMATIC_DISCOVERY_RANGE choose the DDS domain of the whole run.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rclpy.node import Node
from std_msgs.msg import String

from gpg_core.cli.errors import reports_user_errors
from gpg_core.evaluation import summary_table
from gpg_core.policy_folder import load_policy
from gpg_core.robot_controller import RobotController
from gpg_core.scenario import load_scenario
from gpg_msgs_py import runtime, topics
from gpg_ros.bag_analysis import BagError, read_bag, write_plots
from gpg_ros.recorder import BagRecorder, run_topics


EXPIRED_WARNING = 0.02  # share of expired commands above which a real-time run says the agents fell behind


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gpg-swarm", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, metavar="DIR")
    p.add_argument("--scenario", required=True, metavar="FILE")
    p.add_argument("--bag", required=True, metavar="DIR", help="new bag folder (must not exist)")
    p.add_argument("--lockstep", action="store_true", help="advance a step only once every robot's command arrived")
    p.add_argument("--max-time", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--robots-per-process", type=int, default=50, metavar="M")
    p.add_argument("--process-per-robot", action="store_true")
    p.add_argument("--twist-stamped", action="store_true", help="commands as geometry_msgs/TwistStamped")
    p.add_argument("--hop-deadline", type=float, default=None, metavar="S",
                   help="per-round wait for neighbours (default 5 s in lockstep, the agents' dt / 4 in real time)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


class StatusListener(Node):
    """Keeps the newest /swarm/status."""

    def __init__(self):
        super().__init__("gpg_swarm_status")
        self.status: dict | None = None
        self.received = 0
        self.create_subscription(String, topics.STATUS, self._on_status, topics.LATCHED)


    def _on_status(self, msg: String) -> None:
        self.status = json.loads(msg.data)
        self.received += 1


def child_commands(args, num_robots: int) -> list[list[str]]:
    """The command lines of the simulator and the agent processes."""
    python = sys.executable
    lockstep = "true" if args.lockstep else "false"
    stamped = "true" if args.twist_stamped else "false"
    deadline = args.hop_deadline if args.hop_deadline is not None else (5.0 if args.lockstep else -1.0)
    commands = [[python, "-m", "gpg_sim_node.sim_node", "--ros-args", "-p", f"scenario:={args.scenario}",
                 "-p", f"policy:={args.policy}", "-p", f"lockstep:={lockstep}", "-p", f"max_time:={args.max_time}",
                 "-p", f"twist_stamped:={stamped}", "-p", "wait_for_subscribers:=2"]]
    if args.process_per_robot:
        for robot in range(num_robots):
            commands.append([python, "-m", "gpg_ros.robot_agent", "--ros-args", "-r", f"__ns:=/robot_{robot}",
                             "-p", f"policy:={args.policy}", "-p", f"lockstep:={lockstep}",
                             "-p", f"twist_stamped:={stamped}", "-p", f"hop_deadline:={deadline}"])
        return commands
    per_process = max(1, args.robots_per_process)
    for start in range(0, num_robots, per_process):
        command = [python, "-m", "gpg_ros.agent_host", "--policy", args.policy,
                   "--robots", f"{start}:{min(num_robots, start + per_process)}", "--param", f"hop_deadline={deadline}"]
        command += ["--lockstep"] if args.lockstep else []
        command += ["--twist-stamped"] if args.twist_stamped else []
        commands.append(command)
    return commands


def wait_until_recorded(executor, recorder: BagRecorder, agents: list[subprocess.Popen], timeout: float = 120.0) -> None:
    """Spin until the recorder hears a publisher on every agent topic (cmd_vel, features, diagnostics)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not recorder.hears_agents():
        if any(agent.poll() is not None for agent in agents):
            return  # an agent process failed; the run reports it
        executor.spin_once(timeout_sec=0.05)


def flush_recorder(executor, recorder: BagRecorder, listener: StatusListener, status: dict, timeout: float = 5.0) -> None:
    """Spin until the recorder has the final status and every step's poses (they travel on other
    subscriptions than the listener's, so they may still be on their way)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and (recorder.counts[topics.STATUS] < listener.received
                                      or recorder.counts[topics.SWARM_POSES] < status["step"] + 1):
        executor.spin_once(timeout_sec=0.02)


def stop_children(children: list[subprocess.Popen], grace: float = 5.0) -> None:
    """SIGINT, then SIGKILL whatever has not exited after `grace` s."""
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for child in children:
        try:
            child.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


@reports_user_errors("gpg-swarm", BagError)
def main(argv=None) -> int:
    args = parser().parse_args(argv)
    scenario = load_scenario(args.scenario)
    RobotController(load_policy(args.policy), 0)  # a clear error now rather than N of them in the children
    bag = Path(args.bag)
    if bag.exists():
        raise FileExistsError(f"{bag}: the bag folder exists already; choose a new --bag or remove it")
    bag.parent.mkdir(parents=True, exist_ok=True)
    stop = runtime.init([])
    recorder = BagRecorder(bag, run_topics(scenario.num_robots, args.twist_stamped, args.lockstep))
    listener = StatusListener()
    executor = runtime.make_executor()
    executor.add_node(recorder)
    executor.add_node(listener)
    simulator, *agents = child_commands(args, scenario.num_robots)
    children = [subprocess.Popen(command, env=os.environ.copy()) for command in agents]
    wait_until_recorded(executor, recorder, children)  # so the bag has the agents' topics from step 0
    children.insert(0, subprocess.Popen(simulator, env=os.environ.copy()))
    started = time.monotonic()
    shown = 0.0
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.05)
            status = listener.status
            if status and status.get("done"):
                flush_recorder(executor, recorder, listener, status)
                break
            if children[0].poll() is not None:
                print(f"gpg-swarm: error: the simulator exited with code {children[0].returncode}", file=sys.stderr)
                break
            if not args.quiet and status and time.monotonic() - shown > 1.0:
                shown = time.monotonic()
                print(f"gpg-swarm: t = {status['sim_time_s']:.1f} s of {args.max_time:g}, coverage "
                      f"{status['coverage']:.2f}, wall {time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
    finally:
        stop_children(children)
        runtime.shutdown(executor, [recorder, listener])
    status = listener.status or {}
    if not status.get("done"):
        print(f"gpg-swarm: stopped before the run ended ({stop.signal_name or 'simulator gone'}); the bag "
              f"{bag} is closed and readable", file=sys.stderr)
        return 130 if stop else 1
    metrics = status["metrics"]
    wall = status.get("wall_time_s") or (time.monotonic() - started)
    print(summary_table([metrics]))
    print(f"simulated {status['sim_time_s']:.1f} s in {wall:.1f} s of wall time (ratio "
          f"{status['sim_time_s'] / wall if wall > 0 else math.inf:.2f}); "
          + (f"command timeouts {status['command_timeouts']}; " if args.lockstep
             else f"expired commands {status.get('commands_expired', 0)}; ")
          + f"bag {bag}")
    expired_share = status.get("commands_expired", 0) / max(1, status.get("step", 0) * scenario.num_robots)
    if not args.lockstep and expired_share > EXPIRED_WARNING:
        print(f"gpg-swarm: warning: {expired_share:.0%} of the robots' commands had expired when the simulator "
              f"stepped: the agents did not keep up with real time on this machine, and robots acting on old "
              f"poses can collide. Run with --lockstep, or fewer robots.", file=sys.stderr)
    if not args.no_plots:
        written = write_plots(read_bag(bag), Path(f"{bag}_plots"))
        print(f"plots: {', '.join(str(p) for p in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
