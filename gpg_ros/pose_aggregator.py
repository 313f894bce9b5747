"""pose_aggregator: a real fleet's `/swarm/poses` from each robot's own odometry.

    ros2 run gpg_ros pose_aggregator --ros-args -p robots:=8 -p world_from_odom:="[0.0, 0.0, 0.0, 2.0, 0.0, 1.57, ...]"

What the simulator (or a motion-capture system) publishes in simulation, built
here from the robots: it subscribes to `/robot_<i>/<odom_topic>`
(nav_msgs/Odometry) for i = 0 .. robots - 1 (or to `odom_topics`, one per
robot, where the bases publish elsewhere), maps each robot's odometry
position p_odom into the world frame with that robot's pose of its odometry
frame, p_world = R(yaw_i) p_odom + (x_i, y_i) (`world_from_odom`, three values
per robot, m, m, rad; empty: every odometry frame is the world frame), and
publishes `/swarm/poses` (geometry_msgs/PoseArray, index = robot id, header
stamp = this node's clock, frame `world`) `rate` times a second.

Staleness: nothing is published until every robot has been heard once (the
agents size the swarm by the first poses). After that, a robot whose newest
odometry is older than `stale_after` s keeps its last pose in the array (the
others keep avoiding where it was last seen, the safe guess for a robot that
stopped) and is reported stale: one WARN line per robot every few seconds and
its status in `/diagnostics`.

TF input is not offered: tf2 is not available here as a wheel, and this node
would have to be tested without it.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node

from gpg_core.drive import Frame2D
from gpg_msgs_py import cdr, runtime, signed_state, state, topics
from gpg_msgs_py.fleet_key import FleetKey
from gpg_msgs_py.diagnostics import OK, WARN, diagnostic_array, diagnostic_status

LOG_EVERY_S = 5.0  # wall s between two log lines of one kind


class PoseAggregator(Node):
    """The node; see the module docstring."""

    def __init__(self, node_name: str = "pose_aggregator", parameter_overrides=None, context=None):
        super().__init__(node_name, parameter_overrides=parameter_overrides or [], context=context)
        declared = {
            "robots": (0, "robots in the fleet, ids 0 .. robots - 1 (required)"),
            "odom_topic": (topics.ODOM, "each robot's odometry topic, relative to its namespace robot_<i>"),
            "odom_topics": ([""], "one odometry topic per robot in id order (a fleet whose bases publish e.g. "
                                  "/tb3_0/odom); ['']: /robot_<i>/<odom_topic> for all"),
            "world_from_odom": ([0.0], "x (m), y (m), yaw (rad) of each robot's odometry frame in the world frame, "
                                       "three values per robot in id order; [] or [0.0]: the world frame for all"),
            "rate": (10.0, "Hz at which /swarm/poses is published"),
            "stale_after": (0.5, "s after which a robot's odometry counts as stale"),
            "fleet_key": ("", "file of the fleet's shared secret: the poses go out signed as well (what keyed agents "
                              "act on); '': an open fleet"),
        }
        for name, (default, description) in declared.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=description, dynamic_typing=True))
        p = {name: self.get_parameter(name).value for name in declared}
        self.count = _whole(p["robots"], "robots", minimum=1)
        self.frames = _frames(p["world_from_odom"], self.count)
        self.period = 1.0 / _positive(p["rate"], "rate", "Hz")
        self.stale_after = _positive(p["stale_after"], "stale_after", "s")
        odom_topic = p["odom_topic"]
        self.fleet_key = FleetKey.load_optional(p["fleet_key"])
        if self.fleet_key is not None:
            self.signed_pub = self.create_publisher(Float64MultiArray, signed_state.POSES_SIGNED, topics.STATE)
        named = [name for name in p["odom_topics"] if name]
        if named and len(named) != self.count:
            raise ValueError(f"parameter odom_topics: {len(named)} topics, expected one per robot: {self.count}")
        odom_topics = named or [f"/{topics.robot_namespace(r)}/{odom_topic.lstrip('/')}" for r in range(self.count)]
        self.latest: list[tuple[np.ndarray, float] | None] = [None] * self.count  # (world xy, node-clock s)
        self._last_log: dict[str, float] = {}
        self.poses_pub = self.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE)  # as the simulator's: a
        # reliable writer serves best-effort readers (the agents in real time) and reliable ones (recorders) alike
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.ROS_DIAGNOSTICS, topics.STATE)
        for robot, topic in enumerate(odom_topics):
            self.create_subscription(Odometry, topic, lambda data, r=robot: self._on_odom(r, data),
                                     topics.SENSOR, raw=True)
        steady = RclpyClock(clock_type=ClockType.STEADY_TIME)  # published at its rate in wall time, stamped on the
        self.create_timer(self.period, self._publish, clock=steady)  # node clock (simulated time under a simulator)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f"pose_aggregator: {self.count} robots' {odom_topic} to {topics.SWARM_POSES} at "
                               f"{1.0 / self.period:g} Hz")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_log.get(kind, -math.inf) >= LOG_EVERY_S:
            self._last_log[kind] = now
            self.get_logger().warning(text)

    def _on_odom(self, robot: int, data: bytes) -> None:
        """Robot `robot`'s odometry (CDR bytes): its position mapped into the world frame."""
        try:
            _, _, raw = cdr.odometry_from_cdr(data)
        except cdr.CdrError as error:
            self._warn(f"odom {robot}", f"robot_{robot}: ignoring odometry: {error}")
            return
        if not all(math.isfinite(v) for v in raw[:2]):
            self._warn(f"odom {robot}", f"robot_{robot}: ignoring odometry with non-finite values")
            return
        self.latest[robot] = (self.frames[robot].point(raw[:2]), self._now())

    def stale(self, now: float) -> list[int]:
        """The robots whose newest odometry is older than stale_after (s) at node-clock time `now`."""
        return [r for r, seen in enumerate(self.latest) if seen is not None and now - seen[1] > self.stale_after]

    def _publish(self) -> None:
        missing = [r for r, seen in enumerate(self.latest) if seen is None]
        if missing:
            self._warn("missing", f"waiting for the odometry of {len(missing)} robots (robot_{missing[0]} first) "
                                  f"before publishing {topics.SWARM_POSES}")
            return
        now = self._now()
        for robot in self.stale(now):
            self._warn(f"stale {robot}", f"robot_{robot}: odometry {now - self.latest[robot][1]:.1f} s old: "
                                         f"its last pose stands in {topics.SWARM_POSES}")
        points = np.array([seen[0] for seen in self.latest])
        stamp = state.seconds_to_stamp(now)
        self.poses_pub.publish(state.encode_points(points, stamp))
        if self.fleet_key is not None:
            self.signed_pub.publish(signed_state.encode(signed_state.POSES_SIGNED, self.fleet_key, stamp, points))

    def _publish_diagnostics(self) -> None:
        now = self._now()
        stale = set(self.stale(now))
        statuses = []
        for robot, seen in enumerate(self.latest):
            if seen is None:
                level, message = WARN, "no odometry yet"
            elif robot in stale:
                level, message = WARN, f"odometry {now - seen[1]:.1f} s old"
            else:
                level, message = OK, "odometry fresh"
            statuses.append(diagnostic_status(f"robot_{robot}: pose", f"robot_{robot}", level, message,
                                              age_s=None if seen is None else round(now - seen[1], 3)))
        self.diag_pub.publish(diagnostic_array(now, statuses))


def _whole(value, name: str, minimum: int) -> int:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
        raise ValueError(f"parameter {name}: {value!r}, expected a whole number >= {minimum}")
    return value


def _positive(value, name: str, unit: str) -> float:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ValueError(f"parameter {name}: {value!r}, expected a number of {unit} > 0")
    return float(value)


def _frames(values, count: int) -> list[Frame2D]:
    """Frame2D per robot from the flat world_from_odom list (3 per robot, or [] / [0.0]: identity for all)."""
    values = list(values)
    if values in ([], [0.0], [0]):
        return [Frame2D() for _ in range(count)]
    if len(values) != 3 * count or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                           and math.isfinite(v) for v in values):
        raise ValueError(f"parameter world_from_odom: {len(values)} values, expected 3 finite numbers (x, y, yaw) "
                         f"per robot: {3 * count}")
    return [Frame2D(float(values[3 * r]), float(values[3 * r + 1]), float(values[3 * r + 2])) for r in range(count)]


def main(argv=None) -> int:
    """Entry point of `ros2 run gpg_ros pose_aggregator`."""
    return runtime.run_node("pose_aggregator", PoseAggregator, (ValueError,), argv)


if __name__ == "__main__":
    sys.exit(main())
