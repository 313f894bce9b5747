"""fleet_markers: what the robots decided, drawn for RViz (config/gpg.rviz).

    ros2 run gpg_ros fleet_markers

Reads `/swarm/poses`, `/goals` and every robot's step diagnostics
(`/robot_<i>/gpg/diagnostics`: the goal it holds and its graph neighbours) and
publishes `/swarm/decisions` (visualization_msgs/MarkerArray, frame `world`)
`rate` times a second: one line from each robot to the goal it holds (the
assignment; green), and one line per pair of graph neighbours (the filter's
communication graph; grey). A robot that holds no goal (a spare) has no line.
It only listens: a fleet runs the same without it.
"""
from __future__ import annotations

import json
import sys

from geometry_msgs.msg import Point, PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from gpg_msgs_py import runtime, state, topics

DECISIONS = "/swarm/decisions"  # visualization_msgs/MarkerArray: assignment lines and the neighbour graph
ASSIGNMENT_COLOUR = (0.1, 0.7, 0.2, 0.9)
GRAPH_COLOUR = (0.5, 0.5, 0.5, 0.6)


class FleetMarkers(Node):
    """The node; see the module docstring."""

    def __init__(self, node_name: str = "fleet_markers", parameter_overrides=None, context=None):
        super().__init__(node_name, parameter_overrides=parameter_overrides or [], context=context)
        self.declare_parameter("rate", 2.0, ParameterDescriptor(description="Hz of /swarm/decisions",
                                                                 dynamic_typing=True))
        rate = self.get_parameter("rate").value
        if not (isinstance(rate, (int, float)) and not isinstance(rate, bool) and 0 < rate <= 100):
            raise ValueError(f"parameter rate: {rate!r}, expected a number from 0 to 100 Hz")
        self.poses = None  # [N, 2] m
        self.goals = None  # [M, 2] m
        self.decided: dict[int, tuple[int, list[int]]] = {}  # robot -> (goal held, graph neighbours)
        self.subscribed: set[int] = set()
        self.create_subscription(PoseArray, topics.SWARM_POSES, self._on_poses, topics.SENSOR)
        self.create_subscription(PoseArray, topics.GOALS, self._on_goals, topics.LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, DECISIONS, topics.STATE)
        self.create_timer(1.0 / rate, self._publish, clock=RclpyClock(clock_type=ClockType.STEADY_TIME))

    def _on_poses(self, msg: PoseArray) -> None:
        try:
            self.poses = state.decode_points(msg)
        except state.StateRejected:
            return
        for robot in range(len(self.poses)):  # each robot's diagnostics, once its id is in the poses
            if robot not in self.subscribed:
                self.subscribed.add(robot)
                self.create_subscription(String, topics.robot_topic(robot, topics.DIAGNOSTICS),
                                         lambda m, r=robot: self._on_diagnostics(r, m), topics.STATE)

    def _on_goals(self, msg: PoseArray) -> None:
        try:
            self.goals = state.decode_points(msg, "goal")
        except state.StateRejected:
            return

    def _on_diagnostics(self, robot: int, msg: String) -> None:
        try:
            step = json.loads(msg.data)
            self.decided[robot] = (int(step.get("goal", -1)), [int(n) for n in step.get("neighbours", [])])
        except (ValueError, TypeError):
            return

    def lines(self) -> tuple[list[tuple], list[tuple]]:
        """(assignment lines, graph edges): pairs of (x, y) points in m, from what was heard last."""
        if self.poses is None:
            return [], []
        count = len(self.poses)
        assignment, graph = [], set()
        for robot, (goal, neighbours) in self.decided.items():
            if robot >= count:
                continue
            if self.goals is not None and 0 <= goal < len(self.goals):
                assignment.append((tuple(self.poses[robot]), tuple(self.goals[goal])))
            graph.update((min(robot, n), max(robot, n)) for n in neighbours if 0 <= n < count and n != robot)
        return assignment, [(tuple(self.poses[a]), tuple(self.poses[b])) for a, b in sorted(graph)]

    def _publish(self) -> None:
        assignment, graph = self.lines()
        markers = MarkerArray()
        for marker_id, (name, segments, colour, width) in enumerate(
                (("assignment", assignment, ASSIGNMENT_COLOUR, 0.03), ("graph", graph, GRAPH_COLOUR, 0.015))):
            marker = Marker(ns=name, id=marker_id, type=Marker.LINE_LIST, action=Marker.ADD)
            marker.header.frame_id = state.WORLD_FRAME
            marker.header.stamp = self.get_clock().now().to_msg()
            marker.scale.x = width
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = colour
            marker.pose.orientation.w = 1.0
            marker.points = [Point(x=float(x), y=float(y), z=0.0) for segment in segments for x, y in segment]
            markers.markers.append(marker)
        self.markers_pub.publish(markers)


def main(argv=None) -> int:
    """Entry point of `ros2 run gpg_ros fleet_markers`."""
    return runtime.run_node("fleet_markers", FleetMarkers, (ValueError,), argv)


if __name__ == "__main__":
    sys.exit(main())
