"""BagRecorder: write every topic of a run into a rosbag2 bag with MCAP storage.

rosbag2 itself is not available here as a wheel, so the node subscribes to
each topic with `raw=True` (the CDR bytes exactly as they crossed DDS) and
writes them with the `rosbags` library: `metadata.yaml` plus one `.mcap`
file, with the standard message definitions of ROS 2 Jazzy, readable by
`ros2 bag`, `rosbags` and `mcap`. Timestamps are receive times (ns since the
epoch), as `ros2 bag record` writes them; the simulation time of a pose is in
its header.

`close()` finishes the bag (footer, metadata); runtime.spin_until calls it on
SIGINT or SIGTERM, so a run stopped halfway still leaves a readable bag.
"""
from __future__ import annotations

import time
from pathlib import Path

from geometry_msgs.msg import PoseArray, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool, Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from gpg_msgs_py import topics

RECORD_DEPTH = 1000  # messages a topic's reader queues while the recorder is busy: with the publishers' depth
# (10 poses) a 10-robot lockstep bag lost 1-4 steps' poses in 4 of 16 runs on a loaded machine


def recording_qos(qos: QoSProfile) -> QoSProfile:
    """`qos` with a queue of RECORD_DEPTH: the recorder takes what its publisher offers, and loses nothing
    to a moment when its process is busy (writing a chunk of the bag, another node of the executor)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=qos.reliability,
                      durability=qos.durability)

def _type_name(msg_class) -> str:
    """geometry_msgs.msg.PoseArray -> 'geometry_msgs/msg/PoseArray'."""
    package = msg_class.__module__.split(".")[0]
    return f"{package}/msg/{msg_class.__name__}"


def run_topics(num_robots: int, twist_stamped: bool, lockstep: bool) -> list[tuple[str, type, object]]:
    """(topic, message class, QoS) of every topic of a gpg-swarm run (feature QoS as the agents publish it)."""
    shared = [
        (topics.CLOCK, Clock, topics.STATE),
        (topics.SWARM_POSES, PoseArray, topics.STATE),
        (topics.GOALS, PoseArray, topics.LATCHED),
        (topics.OBSTACLES, Float64MultiArray, topics.LATCHED),
        (topics.MARKERS, MarkerArray, topics.LATCHED),
        (topics.STATUS, String, topics.LATCHED),
        (topics.SCENARIO, String, topics.LATCHED),
        (topics.ROS_DIAGNOSTICS, DiagnosticArray, topics.STATE),
        (topics.ESTOP, Bool, topics.LATCHED),
    ]
    cmd_type = TwistStamped if twist_stamped else Twist
    per_robot = []
    for i in range(num_robots):
        per_robot += [
            (topics.robot_topic(i, topics.ODOM), Odometry, topics.STATE),
            (topics.robot_topic(i, topics.CMD_VEL), cmd_type, topics.STATE),
            (topics.features_topic(i), Float64MultiArray, topics.FEATURES_LOCKSTEP if lockstep else topics.FEATURES_REALTIME),
            (topics.assignment_topic(i), Float64MultiArray,
             topics.ASSIGNMENT_LOCKSTEP if lockstep else topics.ASSIGNMENT_REALTIME),
            (topics.robot_topic(i, topics.DIAGNOSTICS), String, topics.STATE),
        ]
    return shared + per_robot


class BagRecorder(Node):
    """Records `topic_list` [(topic, message class, QoS)] into the new bag folder `bag`."""

    def __init__(self, bag: str | Path, topic_list, node_name: str = "gpg_recorder", context=None):
        super().__init__(node_name, context=context)
        self.path = Path(bag)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: the bag folder exists already; choose a new --bag or remove it")
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.counts: dict[str, int] = {}
        self.last_write = time.monotonic()  # when the last message was written (monotonic s)
        self.final_status = False  # the simulator's final /swarm/status is in the bag
        self.subscriptions_by_topic: dict[str, object] = {}
        self._open = True
        for topic, msg_class, qos in topic_list:
            connection = self.writer.add_connection(topic, _type_name(msg_class), typestore=typestore)
            self.counts[topic] = 0
            self.subscriptions_by_topic[topic] = self.create_subscription(
                msg_class, topic, lambda data, c=connection, t=topic: self._write(c, t, data), recording_qos(qos),
                raw=True)

    def hears_agents(self, absent: set[int] = frozenset()) -> bool:
        """Every robot topic an agent publishes (cmd_vel, features, diagnostics) has a matched publisher,
        but those of the robots `absent` (agents that start later)."""
        skipped = tuple(f"/{topics.robot_namespace(i)}/" for i in absent)
        agent_topics = [t for t in self.subscriptions_by_topic
                        if t.endswith((f"/{topics.CMD_VEL}", f"/{topics.FEATURES}", f"/{topics.DIAGNOSTICS}"))
                        and not t.startswith(skipped or ("\0",))]
        return all(self.subscriptions_by_topic[t].get_publisher_count() >= 1 for t in agent_topics)

    def _write(self, connection, topic: str, data: bytes) -> None:
        if self._open:
            self.writer.write(connection, time.time_ns(), data)
            self.counts[topic] += 1
            self.last_write = time.monotonic()
            if topic == topics.STATUS and b'"done": true' in data:  # the simulator's final status (JSON in CDR)
                self.final_status = True

    def close(self) -> None:
        """Finish the bag; later messages are dropped. Safe to call twice."""
        if self._open:
            self._open = False
            self.writer.close()
