"""Topic names and QoS profiles of the runtime (the table in ARCHITECTURE.md).

Robot topics are relative names (`odom`, `cmd_vel`, `gpg/features`), so a node
started in namespace `robot_<i>` places them under `/robot_<i>/`. A robot
listens to the feature topic of each of its graph neighbours by its absolute
name, `features_topic(j)`.

QoS:
- FEATURES_LOCKSTEP: reliable, transient local, keep last 8. Lockstep must
  reproduce the centralized rollout exactly, so no exchange may be lost; the
  transient-local history lets a robot that has just subscribed to a new
  neighbour still get the rounds that neighbour sent before the match. In
  lockstep no robot is more than a step ahead of another, so two steps of the
  largest shipped policy's 4 rounds suffice; each new match replays the whole
  history, so a deeper one only costs.
- FEATURES_REALTIME: best effort, volatile, keep last 16. In real-time mode a
  late vector is worth less than the next one; the per-hop deadline and the
  reweighting of S cover what is lost. The depth is that of the reader's
  queue: each neighbour sends rounds x feature_repeats messages per step
  (4 for the shipped policy), and a process hosting many agents may fall a
  few steps behind; keep last 4 then dropped a step's messages before they
  were read, which made goal swaps one-sided on a loaded machine.
- FEATURES_REALTIME_DELAYED: best effort, volatile, keep last 2, for a policy
  with the delayed exchange: a robot sends one message a step (feature_repeats
  copies, 2 in real time) and a step takes each neighbour's newest. A deeper
  queue hands a process that falls behind its messages oldest first: 100
  robots at rate 1 on 2 cores (two agent hosts) read them 3-6 s late, older
  than any step takes (keep last 2: 0.1-0.5 s).
- ASSIGNMENT_LOCKSTEP: reliable, transient local, keep last 16: a lockstep step has
  dt / round_time_s (5) rounds, each awaited; three steps' worth for a late match.
- ASSIGNMENT_REALTIME: best effort, volatile, keep last 8: a round takes every message
  that came since the round before (entries are news), so a queue of a few rounds.
- STATE: reliable, keep last 10 for odometry, poses and commands as published,
  and as the agents take poses and odometry in lockstep.
- SENSOR: best effort, keep last 1: how the agents take poses and odometry in
  asynchronous runs (the newest, never a queue of stale ones).
- LATCHED: reliable, transient local, keep last 1 for the goal list and the
  obstacles, which are published once and must reach late joiners.
- SIGNED_SENSOR, SIGNED_LATCHED: how a keyed fleet's agents read the signed
  companions (gpg_msgs_py.signed_state), as SENSOR and LATCHED but keep last 8:
  a reader's keep-last history is shared by every writer of the topic, so at
  depth 1 a forged message that arrives just after the fleet's replaces it
  before the agent takes it (an intruder's signed poses at 10 Hz slowed a
  30-robot run; an e-stop could be lost). The agent takes each and keeps what
  verifies; the fleet's writers also repeat their latched companions.
"""
from __future__ import annotations

import re

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CLOCK = "/clock"
SWARM_POSES = "/swarm/poses"
GOALS = "/goals"
OBSTACLES = "/obstacles"
MARKERS = "/swarm/markers"
STATUS = "/swarm/status"  # std_msgs/String JSON: progress, then the metrics with "done": true
SCENARIO = "/swarm/scenario"  # std_msgs/String JSON: the scenario file, latched
ODOM = "odom"
CMD_VEL = "cmd_vel"
FEATURES = "gpg/features"
ASSIGNMENT = "gpg/assignment"  # the assignment protocol's messages (gpg_msgs_py.assignment)
DIAGNOSTICS = "gpg/diagnostics"  # std_msgs/String JSON per step, for analysis
ROS_DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray: OK / WARN / ERROR per robot (rqt_robot_monitor)
ESTOP = "/swarm/estop"  # std_msgs/Bool, latched: true = every robot commands zero

_ROBOT_NAME = re.compile(r"^robot_(0|[1-9][0-9]*)$")

FEATURES_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=8, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
FEATURES_REALTIME = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16, reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
FEATURES_REALTIME_DELAYED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2,
                                       reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
ASSIGNMENT_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
ASSIGNMENT_REALTIME = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=8, reliability=ReliabilityPolicy.BEST_EFFORT,
                                 durability=DurabilityPolicy.VOLATILE)
STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
# Asynchronous runs: a robot acts on the newest poses and odometry, never on a queue of stale ones.
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIGNED_SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=8, reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE)
SIGNED_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=8, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)


def robot_namespace(robot_id: int) -> str:
    """0 -> 'robot_0'."""
    if robot_id < 0:
        raise ValueError(f"robot id {robot_id} is negative")
    return f"robot_{robot_id}"


def robot_id_from_name(name: str) -> int:
    """'robot_12' or '/robot_12' -> 12; ValueError otherwise."""
    match = _ROBOT_NAME.match(name.strip("/"))
    if not match:
        raise ValueError(f"{name!r} is not a robot name of the form robot_<i>")
    return int(match.group(1))


def robot_topic(robot_id: int, relative: str) -> str:
    """Absolute name of a robot's relative topic: (3, 'odom') -> '/robot_3/odom'."""
    return f"/{robot_namespace(robot_id)}/{relative}"


def features_topic(robot_id: int) -> str:
    """The topic robot `robot_id` publishes its feature vectors on."""
    return robot_topic(robot_id, FEATURES)


def assignment_topic(robot_id: int) -> str:
    """The topic robot `robot_id` publishes its assignment messages on."""
    return robot_topic(robot_id, ASSIGNMENT)
