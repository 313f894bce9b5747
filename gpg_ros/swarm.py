"""gpg-swarm: run a scenario over real DDS with one robot_agent node per robot, record a bag.

    gpg-swarm --policy policies/single_integrator --scenario scenarios/n100/F1-ring-100.json --bag runs/ring.bag --lockstep

Starts the simulator node and N robot_agent nodes (in processes of
`--robots-per-process` nodes each, by default spread over the CPU cores, or one
process per robot with `--process-per-robot`), records every topic of the run into a rosbag2 MCAP
bag, waits until the simulator reports the run done (`--max-time`, or every
goal covered for 2 s), prints the metrics and writes the plots (trajectories,
coverage, per-robot latency) into `<bag>_plots/` beside the bag. Ctrl-C or
SIGTERM stops the run and still closes the bag.

Every child process inherits the environment, so ROS_DOMAIN_ID and
ROS_AUTOMATIC_DISCOVERY_RANGE choose the DDS domain of the whole run. A
simulated run keeps its DDS traffic on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE
defaults to LOCALHOST here, not DDS's subnet, so a lab network with real robots
never hears it) unless the variable is set. Two runs on one domain merge
silently (the agents of one act on the other's poses), so gpg-swarm listens
for DOMAIN_CHECK_S first and refuses to start, in one line, when a simulator,
a run's status or robot agents are already live on its domain.

Asynchronous runs (no --lockstep) and the network laboratory:
- `--rate R`: the simulator steps R simulated seconds per wall second and
  publishes /clock; every agent runs on it (use_sim_time), so 100 agents on 2
  cores at R = 0.25 behave as 100 agents on computers of their own;
- `--hosts H`: H agent hosts in network namespaces on one bridge, plus host 0
  for the simulator, the recorder and this launcher (gpg_ros.netlab), DDS over
  UDPv4 with subnet discovery; `--loss`, `--bandwidth` and `--partition` are
  the hosts' kernels' doing;
- `--kill`, `--join`, `--estop`, `--delay`: gpg_ros.fault_plan; a killed or
  joining robot's agent runs in a process of its own.
With `--loss` agents send every feature message twice and the simulator its
odometry and poses three times (best-effort links lose each copy on its own);
otherwise, with no link that loses them, once (the copies' CPU ages the poses).
Fault times are simulated seconds, played against /clock. The summary names
dead and cut-off agents and tells them apart from an overloaded machine
(gpg_ros.fault_report).
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Float64MultiArray, String

from gpg_core.assignment.notes import memory_problem, scene_notes
from gpg_core.cli.errors import reports_user_errors
from gpg_core.evaluation import summary_table
from gpg_core.policy_folder import load_policy
from gpg_core.robot_controller import RobotController
from gpg_core.scenario import ScenarioError, load_scenario
from gpg_msgs_py import runtime, signed_state, state, topics
from gpg_msgs_py.fleet_key import FleetKey, FleetKeyError
from gpg_ros.bag_analysis import BagError, read_bag, write_plots
from gpg_ros.fault_plan import Event, FaultPlan, FaultPlanError, fault_plan, host_of_robot
from gpg_ros.fault_report import fault_lines
from gpg_ros.goals_publisher import GOALS_REQUEST
from gpg_ros.intruder import parse_what
from gpg_ros.netlab import LabUnavailable, NetworkLab
from gpg_ros.recorder import BagRecorder, run_topics


PR_SET_PDEATHSIG = 1  # linux/prctl.h
MAX_ROBOTS_PER_PROCESS = 50  # default cap: one Python process runs its agents on one core
LOCKSTEP_COMMAND_TIMEOUT_S = 10.0  # wall s a lockstep step waits for missing commands (sim_node command_timeout).
# With 5 s (a round's deadline 1.7 s), two test suites at once on 2 cores with the auction's rounds left one robot a
# neighbour short in one step of the 11-robot lockstep run (3.7 mm off gpg-eval)
EXPIRED_WARNING = 0.02  # share of expired commands above which a real-time run says the agents fell behind


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gpg-swarm", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, metavar="DIR")
    p.add_argument("--scenario", required=True, metavar="FILE")
    p.add_argument("--bag", required=True, metavar="DIR", help="new bag folder (must not exist)")
    p.add_argument("--lockstep", action="store_true", help="advance a step only once every robot's command arrived")
    p.add_argument("--max-time", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--robots-per-process", type=int, default=None, metavar="M",
                   help="agents per process (default: the robots spread over the CPU cores, at most "
                        f"{MAX_ROBOTS_PER_PROCESS} per process)")
    p.add_argument("--process-per-robot", action="store_true")
    p.add_argument("--twist-stamped", action="store_true", help="commands as geometry_msgs/TwistStamped")
    p.add_argument("--fleet-key", metavar="FILE", default=None,
                   help="the fleet's shared secret (a file only its owner can read): every agent signs its robot "
                        "messages with it and refuses those without its authenticator (gpg_msgs_py.fleet_key)")
    p.add_argument("--intruder", action="append", default=[], metavar="WHAT:T0:T1[:RATE]",
                   help="a participant without the fleet key publishes forged WHAT (goals, estop, obstacles, poses, "
                        "and features or replays of robot 0's messages) from T0 to T1 simulated s, RATE a second "
                        "(default 10; repeatable; gpg_ros.intruder); the summary adds up what the agents refused")
    p.add_argument("--bridge", action="store_true",
                   help="drive the run through the real-fleet bridge: the simulator publishes only each robot's "
                        "odometry, pose_aggregator builds /swarm/poses from it, goals_publisher publishes the goals "
                        "and each of the scenario's goal changes, sent to it on /swarm/goals_request at its time "
                        "(real time only)")
    p.add_argument("--hop-deadline", type=float, default=None, metavar="S",
                   help="per-round wait for neighbours (default in lockstep: 5 s / (rounds + 1), the rounds of a step "
                        "ending before the simulator's 5 s wait for commands; the agents' dt / 4 in real time)")
    p.add_argument("--agent-param", action="append", default=[], metavar="NAME=VALUE", type=agent_param,
                   help="a robot_agent parameter for every agent, e.g. feature_repeats=1 (repeatable)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    lab = p.add_argument_group("asynchronous runs and the network laboratory (times in simulated s)")
    lab.add_argument("--rate", type=float, default=1.0, metavar="R",
                     help="simulated s per wall s without --lockstep (real-time factor, default 1)")
    lab.add_argument("--hosts", type=int, default=0, metavar="H",
                     help="spread the agents over H network namespaces on a bridge (needs root and ip)")
    lab.add_argument("--loss", type=float, default=0.0, metavar="P",
                     help="drop each UDP packet into each agent host with probability P (nftables)")
    lab.add_argument("--bandwidth", type=float, default=None, metavar="MBIT", help="cap each agent host's link")
    lab.add_argument("--delay", default=None, metavar="D[:J]", help="agents see every message D +- J s late")
    lab.add_argument("--partition", action="append", default=[], metavar="H:T0:T1",
                     help="cut agent host H off from T0 to T1 (repeatable)")
    lab.add_argument("--kill", action="append", default=[], metavar="I:T",
                     help="SIGKILL robot I's agent at T (repeatable)")
    lab.add_argument("--join", action="append", default=[], metavar="I:T",
                     help="start robot I's agent at T (repeatable)")
    lab.add_argument("--estop", action="append", default=[], metavar="T0:T1", help="/swarm/estop true from T0 to T1")
    return p


def agent_param(text: str) -> tuple[str, object]:
    """'feature_repeats=1' -> ('feature_repeats', 1) (the value read as YAML), checked by robot_agent's own rule
    (gpg_ros.agent_parameters): an unknown name or a bad value stops gpg-swarm before it starts anything."""
    import yaml

    from gpg_ros import agent_parameters

    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE")
    if name not in agent_parameters.BY_NAME:
        raise argparse.ArgumentTypeError(agent_parameters.unknown_name_error(name))
    try:
        return name, agent_parameters.checked({name: yaml.safe_load(value)}, given={name})[name]
    except (ValueError, yaml.YAMLError) as error:
        raise argparse.ArgumentTypeError(str(error).splitlines()[0]) from None


class StatusListener(Node):
    """Keeps the newest /swarm/status and /clock (simulated s), asserts /swarm/estop and requests goal lists (with
    the fleet key, signed)."""

    def __init__(self, fleet_key: FleetKey | None = None):
        super().__init__("gpg_swarm_status")
        self.status: dict | None = None
        self.sim_time = 0.0
        self.create_subscription(String, topics.STATUS, self._on_status, topics.LATCHED)
        self.create_subscription(Clock, topics.CLOCK, self._on_clock, topics.STATE)
        self.estop_pub = self.create_publisher(Bool, topics.ESTOP, topics.LATCHED)
        self.goals_request_pub = self.create_publisher(PoseArray, GOALS_REQUEST, topics.LATCHED)
        self.fleet_key = fleet_key
        if fleet_key is not None:  # a keyed fleet's e-stop and goal requests go out signed (gpg_msgs_py.signed_state)
            self.signed_estop_pub = self.create_publisher(Float64MultiArray, signed_state.ESTOP_SIGNED, topics.LATCHED)
            self.signed_request_pub = self.create_publisher(Float64MultiArray, signed_state.GOALS_REQUEST_SIGNED,
                                                            topics.LATCHED)
            self.signed_estop: bytes | None = None  # the last one, repeated (signed_state.REPEAT_S)
            self.create_timer(signed_state.REPEAT_S, self._repeat_signed_estop)

    def estop(self, on: bool, now: float) -> None:
        """/swarm/estop (and, keyed, its signed companion, repeated) at simulated time `now` (s)."""
        self.estop_pub.publish(Bool(data=on))
        if self.fleet_key is not None:
            self.signed_estop = signed_state.encode(signed_state.ESTOP_SIGNED, self.fleet_key,
                                                    state.seconds_to_stamp(now), [1.0 if on else 0.0])
            self.signed_estop_pub.publish(self.signed_estop)

    def _repeat_signed_estop(self) -> None:
        """The last signed e-stop again (same stamp): a forged one published just after it would otherwise be
        the one a reader's queue keeps."""
        if self.signed_estop is not None:
            self.signed_estop_pub.publish(self.signed_estop)

    def request_goals(self, goals, now: float) -> None:
        """A new goal list for the goals publisher (keyed: signed) at simulated time `now` (s)."""
        stamp = state.seconds_to_stamp(now)
        if self.fleet_key is None:
            self.goals_request_pub.publish(state.encode_points(goals, stamp))
        else:
            self.signed_request_pub.publish(signed_state.encode(signed_state.GOALS_REQUEST_SIGNED, self.fleet_key,
                                                                stamp, goals))

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = max(self.sim_time, state.stamp_to_seconds(msg.clock))


    def _on_status(self, msg: String) -> None:
        self.status = json.loads(msg.data)


@dataclass
class AgentProcess:
    """One agent process to start: its robots, its host (0: no laboratory), its command line."""

    robots: list[int]
    host: int
    command: list[str]
    popen: subprocess.Popen | None = None


def simulator_command(args, plan: FaultPlan) -> list[str]:
    """The simulator's command line."""
    lockstep = "true" if args.lockstep else "false"
    stamped = "true" if args.twist_stamped else "false"
    command = [sys.executable, "-m", "gpg_sim_node.sim_node", "--ros-args", "-p", f"scenario:={args.scenario}",
               *(["-p", f"fleet_key:={Path(args.fleet_key).resolve()}"] if args.fleet_key else []),
               "-p", f"policy:={args.policy}", "-p", f"lockstep:={lockstep}", "-p", f"max_time:={args.max_time}",
               "-p", f"twist_stamped:={stamped}", "-p", "wait_for_subscribers:=2", "-p", f"rate:={args.rate}",
               "-p", f"command_timeout:={LOCKSTEP_COMMAND_TIMEOUT_S}"]
    if args.bridge:  # each odometry is read by its agent, the recorder and the pose aggregator
        command += ["-p", "bridge:=true", "-p", "wait_for_subscribers:=3"]
    if not plan.loss:
        command += ["-p", "sensor_repeats:=1"]  # as the agents' feature_repeats (agent_parameters)
    if plan.joins:  # a string of ids ("3,7"; an empty value cannot be passed as a ROS argument)
        command += ["-p", f"late_robots:={','.join(str(r) for r in sorted(plan.joins))},"]
    return command


def agent_parameters(args, plan: FaultPlan) -> dict:
    """Parameters every agent of the run gets (as YAML-readable values)."""
    deadline = args.hop_deadline if args.hop_deadline is not None else (
        lockstep_hop_deadline(load_policy(args.policy).weights.exchange_rounds) if args.lockstep else -1.0)
    params = {"hop_deadline": deadline, "use_sim_time": not args.lockstep}
    if not plan.loss:  # copies guard against lossy links: --loss; loopback and the laboratory's veth lose none
        params["feature_repeats"] = 1
    if args.fleet_key:
        params["fleet_key"] = str(Path(args.fleet_key).resolve())
    params.update(dict(args.agent_param))
    if plan.delay:
        params.update(receive_delay=plan.delay, receive_jitter=plan.jitter)
    return params


DOMAIN_CHECK_S = 1.0  # wall s gpg-swarm listens for another run on its domain before it starts its own (and it
# looks again once its agents are up, before it starts the simulator)


def refuse_a_busy_domain(executor, node, listen: float = DOMAIN_CHECK_S, agents: bool = True,
                         watched: tuple[str, ...] = (topics.CLOCK, topics.SWARM_POSES, topics.STATUS)) -> None:
    """Raise runtime.DomainError (one line) when, within `listen` wall s (at least one look), `node` sees
    publishers of a run's topics on its domain that are not this run's: a simulator (`watched`: /clock,
    /swarm/poses), a run's status, or (`agents`: before this run has started its own) robot agents (their
    exchange topics)."""
    agent_topics = ("/" + topics.FEATURES, "/" + topics.ASSIGNMENT) if agents else ()  # each robot's
    end = time.monotonic() + listen
    while True:
        names = [name for name, _ in node.get_topic_names_and_types()]
        seen = [name for name in names if name in watched or name.endswith(agent_topics)]
        busy = {name: node.count_publishers(name) for name in seen}
        busy = {name: count for name, count in busy.items() if count}
        if busy:
            domain = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
            shown = ", ".join(f"{count} publisher{'s' if count > 1 else ''} of {name}"
                              for name, count in list(busy.items())[:3]) + (", ..." if len(busy) > 3 else "")
            raise runtime.DomainError(
                f"another run is live on ROS_DOMAIN_ID={domain} ({shown}): two runs on one domain merge and each "
                f"acts on the other's poses; stop it, or run this one with ROS_DOMAIN_ID set to a free domain")
        if time.monotonic() >= end:
            return
        executor.spin_once(timeout_sec=0.05)


def lockstep_hop_deadline(rounds: int) -> float:
    """Wall s a lockstep round waits for a missing neighbour: the step's rounds end before the simulator
    stops waiting for the step's commands (LOCKSTEP_COMMAND_TIMEOUT_S), so a robot beside a silent one
    still acts. When the simulator gave up first, every round of its neighbours ran to the deadline in
    the steps after too."""
    return LOCKSTEP_COMMAND_TIMEOUT_S / (rounds + 1)


def default_robots_per_process(num_robots: int) -> int:
    """Agents per process when --robots-per-process is not given: the robots spread over the CPU cores
    (one process runs Python on one core: 30 agents at rate 1 kept one core at 82 % and acted on poses
    0.10 s old, in two processes 0.05 s), at most MAX_ROBOTS_PER_PROCESS."""
    return min(MAX_ROBOTS_PER_PROCESS, max(1, math.ceil(num_robots / (os.cpu_count() or 1))))


def agent_processes(args, plan: FaultPlan, num_robots: int) -> list[AgentProcess]:
    """The agent processes: robots grouped per host into processes of --robots-per-process (one per
    robot with --process-per-robot, and for every killed or joining robot)."""
    params = agent_parameters(args, plan)
    per_process = 1 if args.process_per_robot else max(1, args.robots_per_process or default_robots_per_process(
        num_robots))
    groups: list[tuple[list[int], int]] = []
    for host in sorted({host_of_robot(r, num_robots, plan.hosts) for r in range(num_robots)}):
        robots = [r for r in range(num_robots) if host_of_robot(r, num_robots, plan.hosts) == host]
        shared = [r for r in robots if r not in plan.own_process]
        groups += [([r], host) for r in robots if r in plan.own_process]
        groups += [(shared[k:k + per_process], host) for k in range(0, len(shared), per_process)]
    processes = []
    for robots, host in groups:
        command = [sys.executable, "-m", "gpg_ros.agent_host", "--policy", args.policy,
                   "--robots", ",".join(str(r) for r in robots)]
        command += [item for name, value in params.items() for item in ("--param", f"{name}={json.dumps(value)}")]
        command += ["--lockstep"] if args.lockstep else []
        command += ["--twist-stamped"] if args.twist_stamped else []
        processes.append(AgentProcess(robots, host, command))
    return sorted(processes, key=lambda process: process.robots[0])


def wait_until_recorded(executor, recorder: BagRecorder, agents: list[subprocess.Popen], absent: set[int],
                        timeout: float = 120.0) -> None:
    """Spin until the recorder hears a publisher on every agent topic (cmd_vel, features, diagnostics)
    but those of the robots `absent` (joining later)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not recorder.hears_agents(absent):
        if any(agent.poll() is not None for agent in agents):
            return  # an agent process failed; the run reports it
        executor.spin_once(timeout_sec=0.05)


def flush_recorder(executor, recorder: BagRecorder, status: dict, timeout: float = 5.0,
                   limit: float = 60.0, every_step: bool = True) -> None:
    """Spin until the recorder has the final status and (`every_step`) every step's poses (they travel on other
    subscriptions than the listener's, so they may still be on their way): at least `timeout` s, longer
    while the recorder is still writing what it was behind with (a loaded machine: a 100-robot bag had lost
    its final status after 5 s), at most `limit` s. With --bridge the poses are the aggregator's, one per tick of
    its own timer, not one per step, so only the final status is awaited."""
    start = time.monotonic()
    wanted = status["step"] + 1 if every_step else 0  # --bridge: the aggregator's poses follow its own timer
    while not (recorder.final_status and recorder.counts[topics.SWARM_POSES] >= wanted):
        now = time.monotonic()
        if now - start >= limit or (now - start >= timeout and now - recorder.last_write > 1.0):
            break
        executor.spin_once(timeout_sec=0.02)


def die_with_parent() -> None:
    """In a child, before exec: SIGTERM it when the launcher dies, also by SIGKILL or a timeout that
    signals only the launcher (Linux prctl PR_SET_PDEATHSIG), so no agent or simulator outlives its
    run on the run's DDS domain."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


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


def bridge_commands(args, num_robots: int) -> list[list[str]]:
    """--bridge: the pose aggregator over the simulated robots' odometry and the goals publisher of the scenario's
    first goal list, both on the simulator's clock."""
    python = [sys.executable, "-m"]
    keyed = ["-p", f"fleet_key:={Path(args.fleet_key).resolve()}"] if args.fleet_key else []
    rate = 1.0 / load_policy(args.policy).config.dynamics.dt * args.rate  # one poses message per simulated step
    return [python + ["gpg_ros.pose_aggregator", "--ros-args", "-p", f"robots:={num_robots}", "-p", "use_sim_time:=true",
                      "-p", f"rate:={rate:g}", *keyed],
            python + ["gpg_ros.goals_publisher", "--ros-args", "-p", f"goals_file:={args.scenario}", "-p",
                      "use_sim_time:=true", *keyed]]


class GoalChangePlayer:
    """--bridge: each of the scenario's goal changes sent to the goals publisher on /swarm/goals_request at its
    simulated time, as an operator's mission node would."""

    def __init__(self, scenario, listener: "StatusListener"):
        self.pending = list(scenario.goal_changes)
        self.listener = listener

    def play(self, now: float) -> None:
        while self.pending and self.pending[0][0] <= now + 1e-9:
            _, goals = self.pending.pop(0)
            self.listener.request_goals(goals, now)


class FaultPlayer:
    """Plays a FaultPlan's events against the simulated time (see gpg_ros.fault_plan)."""

    def __init__(self, plan: FaultPlan, lab: NetworkLab | None, listener: StatusListener,
                 processes: list[AgentProcess], start):
        self.pending = plan.events()
        self.lab, self.listener, self.start = lab, listener, start
        self.process_of = {robot: process for process in processes for robot in process.robots}
        self.done: list[str] = []  # what was carried out, for the summary
        self.killed: dict[int, float] = {}

    def play(self, now: float) -> None:
        """Carry out every event due at simulated time `now` (s)."""
        while self.pending and self.pending[0].t <= now + 1e-9:
            self._carry_out(self.pending.pop(0), now)

    def _carry_out(self, event: Event, now: float) -> None:
        if event.kind == "kill":
            process = self.process_of[event.target].popen
            if process is not None and process.poll() is None:
                process.send_signal(signal.SIGKILL)
            self.killed[event.target] = now
        elif event.kind == "join":
            self.start(self.process_of[event.target])
        elif event.kind in ("cut", "heal"):
            self.lab.set_link(event.target, up=event.kind == "heal")
        else:
            self.listener.estop(event.kind == "estop", now)
        what = {"kill": f"robot_{event.target} killed", "join": f"robot_{event.target} joined",
                "cut": f"host {event.target} cut off", "heal": f"host {event.target} reconnected",
                "estop": "e-stop asserted", "release": "e-stop released"}[event.kind]
        self.done.append(f"t = {now:.2f} s: {what}")


def build_lab(plan: FaultPlan) -> NetworkLab | None:
    """The laboratory of --hosts (this process moved into host 0), or None without it."""
    if not plan.hosts:
        return None
    lab = NetworkLab(plan.hosts)
    lab.create()
    try:
        for host in range(1, plan.hosts + 1):
            if plan.loss:
                lab.set_loss(host, plan.loss)
            if plan.bandwidth_mbit:
                lab.set_bandwidth(host, plan.bandwidth_mbit)
        lab.enter(0)  # the recorder, the status listener and the fault player live on host 0
        os.environ.update(NetworkLab.environment())
    except BaseException:
        lab.close()
        raise
    return lab


def describe_layout(plan: FaultPlan, processes: list[AgentProcess], lab: NetworkLab | None) -> str:
    if lab is None:
        return f"{len(processes)} agent processes"
    hosts = ", ".join(f"host {h} ({lab.address(h)}): robots "
                      f"{min(r for p in processes if p.host == h for r in p.robots)}.."
                      f"{max(r for p in processes if p.host == h for r in p.robots)}"
                      for h in range(1, plan.hosts + 1) if any(p.host == h for p in processes))
    faults = plan.network_faults()
    return (f"laboratory: host 0 ({lab.address(0)}): simulator and recorder; {hosts}"
            + (f"; {faults}" if faults else ""))


@reports_user_errors("gpg-swarm", BagError, FaultPlanError, LabUnavailable, runtime.DomainError, FleetKeyError)
def main(argv=None) -> int:
    args = parser().parse_args(argv)
    runtime.check_domain_id()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # the children inherit it
    scenario = load_scenario(args.scenario)
    policy = load_policy(args.policy)
    RobotController(policy, 0)  # a clear error now rather than N of them in the children
    if args.fleet_key:
        FleetKey.load(args.fleet_key)  # a key others can read, or none at all: one line now
    problem = memory_problem(policy.config, scenario.num_robots)
    if problem:
        raise ScenarioError(f"{scenario.name}: {problem}")
    for note in scene_notes(policy.config, scenario):
        print(f"gpg-swarm: note: {note}", file=sys.stderr)
    if not args.rate > 0:
        raise FaultPlanError(f"--rate {args.rate}: expected a positive real-time factor")
    if args.lockstep and args.rate != 1.0:
        raise FaultPlanError("--rate is for asynchronous runs; lockstep runs as fast as the agents allow")
    if args.hosts < 0:
        raise FaultPlanError(f"--hosts {args.hosts}: expected a number of hosts >= 1")
    for text in args.intruder:
        try:
            parse_what(text)
        except ValueError as error:
            raise FaultPlanError(str(error)) from None
    if args.bridge and args.lockstep:
        raise FaultPlanError("--bridge drives the run as a real fleet, in real time: drop --lockstep")
    plan = fault_plan(scenario.num_robots, args.hosts, args.kill, args.join, args.partition, args.estop, args.delay,
                      args.loss, args.bandwidth, args.lockstep)
    bag = Path(args.bag)
    if bag.exists():
        raise FileExistsError(f"{bag}: the bag folder exists already; choose a new --bag or remove it")
    bag.parent.mkdir(parents=True, exist_ok=True)
    lab = build_lab(plan)
    try:
        return run_swarm(args, scenario, plan, lab, bag)
    finally:
        if lab is not None:
            lab.close()


def run_swarm(args, scenario, plan: FaultPlan, lab: NetworkLab | None, bag: Path) -> int:
    stop = runtime.init([])
    recorder = BagRecorder(bag, run_topics(scenario.num_robots, args.twist_stamped, args.lockstep))
    listener = StatusListener(FleetKey.load_optional(args.fleet_key))
    executor = runtime.make_executor()
    executor.add_node(recorder)
    executor.add_node(listener)
    try:
        refuse_a_busy_domain(executor, listener)
    except runtime.DomainError:
        runtime.shutdown(executor, [recorder, listener])
        shutil.rmtree(bag, ignore_errors=True)
        raise
    processes = agent_processes(args, plan, scenario.num_robots)
    env = os.environ.copy()

    def launch(host: int, argv: list[str]) -> subprocess.Popen:
        return subprocess.Popen(lab.command(host, argv) if lab is not None else argv, env=env,
                                preexec_fn=die_with_parent)

    def start(process: AgentProcess) -> None:
        process.popen = launch(process.host, process.command)

    for process in processes:
        if not set(process.robots) & set(plan.joins):
            start(process)
    bridge = [launch(0, command) for command in bridge_commands(args, scenario.num_robots)] if args.bridge else []

    if not args.quiet:
        print(f"gpg-swarm: {scenario.num_robots} robots, {describe_layout(plan, processes, lab)}", file=sys.stderr)
    running = [p.popen for p in processes if p.popen is not None]
    wait_until_recorded(executor, recorder, running, set(plan.joins))  # the bag has the agents' topics from step 0
    try:  # discovery on a loaded machine can take longer than the first look: a second before the simulator
        ours = (topics.SWARM_POSES,) if args.bridge else ()  # --bridge: the pose aggregator's, started above
        refuse_a_busy_domain(executor, listener, listen=0.0, agents=False,
                             watched=tuple(t for t in (topics.CLOCK, topics.SWARM_POSES, topics.STATUS) if t not in ours))
    except runtime.DomainError:
        stop_children(running + bridge)
        runtime.shutdown(executor, [recorder, listener])
        shutil.rmtree(bag, ignore_errors=True)
        raise
    simulator = launch(0, simulator_command(args, plan))
    if args.intruder:  # a participant without the key, started after the looks for another run (it is one)
        bridge.append(launch(0, [sys.executable, "-m", "gpg_ros.intruder", "--robots", str(scenario.num_robots),
                                 "--scenario", args.scenario, *[w for t in args.intruder for w in ("--what", t)]]))
    player = FaultPlayer(plan, lab, listener, processes, start)
    goal_changes = GoalChangePlayer(scenario, listener)
    started = time.monotonic()
    shown = 0.0
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.02)
            player.play(listener.sim_time)
            if args.bridge:
                goal_changes.play(listener.sim_time)
            status = listener.status
            if status and status.get("done"):
                flush_recorder(executor, recorder, status, every_step=not args.bridge)
                break
            if simulator.poll() is not None:
                print(f"gpg-swarm: error: the simulator exited with code {simulator.returncode}", file=sys.stderr)
                break
            if not args.quiet and status and time.monotonic() - shown > 1.0:
                shown = time.monotonic()
                print(f"gpg-swarm: t = {status['sim_time_s']:.1f} s of {args.max_time:g}, coverage "
                      f"{status['coverage']:.2f}, wall {time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
    finally:
        stop_children([p.popen for p in processes if p.popen is not None] + [simulator] + bridge)
        runtime.shutdown(executor, [recorder, listener])
    status = listener.status or {}
    if not status.get("done"):
        print(f"gpg-swarm: stopped before the run ended ({stop.signal_name or 'simulator gone'}); the bag "
              f"{bag} is closed and readable", file=sys.stderr)
        return 130 if stop else 1
    report(args, scenario, plan, lab, status, player, processes, bag)
    return 0


def report(args, scenario, plan: FaultPlan, lab: NetworkLab | None, status: dict, player: FaultPlayer,
           processes: list[AgentProcess], bag: Path) -> None:
    """The metrics, the run's pace, what the faults did and which agents were lost, the plots."""
    metrics = status["metrics"]
    wall = status.get("wall_time_s") or 0.0
    print(summary_table([metrics]))
    pace = (f"simulated {status['sim_time_s']:.1f} s in {wall:.1f} s of wall time (ratio "
            f"{status['sim_time_s'] / wall if wall > 0 else math.inf:.2f}")
    pace += f", asked {args.rate:g}); " if not args.lockstep else "); "
    pace += (f"command timeouts {status['command_timeouts']}; " if args.lockstep
             else f"expired commands {status.get('commands_expired', 0)}; ")
    print(pace + f"bag {bag}")
    for line in player.done:
        print(f"  {line}")
    if lab is not None and plan.loss:
        for host in range(1, plan.hosts + 1):
            seen, dropped = lab.udp_counters(host)
            print(f"  host {host}: the kernel dropped {dropped} of {seen} incoming UDP datagrams "
                  f"({dropped / seen if seen else 0:.1%})")
    bag_run = read_bag(bag)
    dead = {robot: f"killed by --kill at {t:.1f} s" for robot, t in player.killed.items()}
    for process in processes:
        code = process.popen.returncode if process.popen is not None else None
        for robot in process.robots:
            if code not in (None, 0, -signal.SIGINT, -signal.SIGKILL) and robot not in dead:
                dead[robot] = f"its agent process exited with code {code}"
    known = dict(dead)
    for host, t0, t1 in plan.partitions:
        for robot in range(scenario.num_robots):
            if host_of_robot(robot, scenario.num_robots, plan.hosts) == host and robot not in known:
                known[robot] = f"host {host} cut off by --partition from {t0:g} to {t1:g} s"
    for robot, t in plan.joins.items():
        known.setdefault(robot, f"joins at {t:g} s (--join)")
    expired = {int(k): v for k, v in status.get("expired_by_robot", {}).items()}
    network = plan.network_faults()
    for line in fault_lines(bag_run.base_levels, expired, status.get("step", 0), scenario.num_robots,
                            known, network):
        print(f"gpg-swarm: {line}", file=sys.stderr)
    if bag_run.refused:
        print("  refused by the agents: " + ", ".join(f"{count} {cause}" for cause, count in
                                                       sorted(bag_run.refused.items())))
    live = {r for r in range(scenario.num_robots) if r not in dead}
    twice = bag_run.goals_held_twice(live)
    if twice:
        print(f"gpg-swarm: warning: goals held by more than one live robot at the end: "
              + "; ".join(f"goal {g}: robots {robots}" for g, robots in sorted(twice.items())), file=sys.stderr)
    expired_share = status.get("commands_expired", 0) / max(1, status.get("step", 0) * scenario.num_robots)
    if not args.lockstep and not dead and not plan.partitions and not network and expired_share > EXPIRED_WARNING:
        print(f"gpg-swarm: warning: {expired_share:.0%} of the robots' commands had expired when the simulator "
              f"stepped: the agents did not keep up on this machine, and robots acting on old poses can collide. "
              f"Run with a lower --rate, --lockstep, or fewer robots.", file=sys.stderr)
    if not args.no_plots:
        written = write_plots(bag_run, Path(f"{bag}_plots"))
        print(f"plots: {', '.join(str(p) for p in written)}")


if __name__ == "__main__":
    sys.exit(main())
