"""goals_publisher: a real fleet's goal list, from a file at start and from a topic while it runs.

    ros2 run gpg_ros goals_publisher --ros-args -p goals_file:=mission.yaml [-p robot_radius:=0.1]

At start it reads `goals_file`: a scenario file (its `goals`, its radii and
obstacles, ARCHITECTURE.md) or a goal file (YAML or JSON: a list of [x, y], or a
mapping with `goals`), and publishes the list on `/goals` (PoseArray, transient
local, so agents that start later get it). While it runs, a goal list published
on `/swarm/goals_request` (PoseArray, world frame) replaces it: the agents take
a new list as a new assignment epoch. Every list is checked before it goes out:
not empty, finite, and coverable (gpg_core.scenario.uncoverable_goal: no two
goals closer than 2 robot_radius, none inside an obstacle of the file); a list
that fails is not published and the reason is logged in one line.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseArray
from std_msgs.msg import Float64MultiArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from gpg_core.scenario import ScenarioError, load_scenario, uncoverable_goal
from gpg_msgs_py import runtime, signed_state, state, topics
from gpg_msgs_py.fleet_key import FleetKey

GOALS_REQUEST = "/swarm/goals_request"  # geometry_msgs/PoseArray: a new goal list for the fleet


def read_goal_file(path: str | Path) -> tuple[np.ndarray, float | None, float | None, np.ndarray]:
    """(goals [M, 2] m, robot_radius m or None, goal_radius m or None, obstacles [K, 3] m) of a scenario file or a
    goal file (a list of [x, y], or a mapping with `goals`); ScenarioError in one line on anything else."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such goal file")
    text = path.read_text()
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as error:  # noqa: BLE001 -- yaml's and json's errors alike: the file is not readable as such
        raise ScenarioError(f"{path}: not a readable goal file ({str(error).splitlines()[0]})") from None
    if isinstance(data, dict) and "starts" in data:
        scenario = load_scenario(path)
        return scenario.goals, scenario.robot_radius, scenario.goal_radius, scenario.obstacles
    goals = data.get("goals") if isinstance(data, dict) else data
    try:
        goals = np.asarray(goals, dtype=np.float64)
    except (TypeError, ValueError):
        goals = np.zeros((0, 3))
    if goals.ndim != 2 or goals.shape[1] != 2:
        raise ScenarioError(f"{path}: expected a list of [x, y] goals, or a mapping with 'goals' (or a scenario file)")
    return goals, None, None, np.zeros((0, 3))


class GoalsPublisher(Node):
    """The node; see the module docstring."""

    def __init__(self, node_name: str = "goals_publisher", parameter_overrides=None, context=None):
        super().__init__(node_name, parameter_overrides=parameter_overrides or [], context=context)
        declared = {
            "goals_file": ("", "scenario or goal file published at start (required)"),
            "robot_radius": (0.0, "m; goals closer than twice this are refused; 0: the scenario file's, else 0.1"),
            "goal_radius": (0.0, "m; for the check against obstacles; 0: the scenario file's, else 0.1"),
            "fleet_key": ("", "file of the fleet's shared secret: goal lists go out signed as well, and requests are "
                              "taken only signed (gpg_msgs_py.signed_state); '': an open fleet"),
        }
        for name, (default, description) in declared.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=description, dynamic_typing=True))
        p = {name: self.get_parameter(name).value for name in declared}
        if not isinstance(p["goals_file"], str) or not p["goals_file"]:
            raise ValueError("no goal file given: set the parameter goals_file:=/path/to/goals.yaml")
        goals, file_robot_radius, file_goal_radius, self.obstacles = read_goal_file(p["goals_file"])
        self.robot_radius = _radius(p["robot_radius"], "robot_radius", file_robot_radius)
        self.goal_radius = _radius(p["goal_radius"], "goal_radius", file_goal_radius)
        problem = self.problem(goals)
        if problem:
            raise ScenarioError(f"{p['goals_file']}: {problem}")
        self.fleet_key = FleetKey.load_optional(p["fleet_key"])
        self.goals_pub = self.create_publisher(PoseArray, topics.GOALS, topics.LATCHED)
        self.create_subscription(PoseArray, GOALS_REQUEST, self._on_request, topics.LATCHED)
        if self.fleet_key is not None:
            self.newer_stamps = signed_state.NewerStamps()
            self.signed_pub = self.create_publisher(Float64MultiArray, signed_state.GOALS_SIGNED, topics.LATCHED)
            self.create_subscription(Float64MultiArray, signed_state.GOALS_REQUEST_SIGNED, self._on_signed_request,
                                     topics.LATCHED, raw=True)
        self.published = 0  # goal lists published
        self.signed_goals: bytes | None = None  # keyed: the list in force, signed once, repeated
        self._publish(goals, f"{len(goals)} goals from {p['goals_file']}")
        if self.fleet_key is not None:  # repeated: a flood of forged lists cannot keep the fleet's from its readers
            self.create_timer(signed_state.REPEAT_S, self._repeat_signed)

    def problem(self, goals: np.ndarray) -> str | None:
        """Why the goal list [M, 2] (m) must not go out, or None."""
        if len(goals) == 0:
            return "the goal list is empty"
        if not np.isfinite(goals).all():
            return f"goal {int(np.flatnonzero(~np.isfinite(goals).all(axis=1))[0])} is not finite"
        return uncoverable_goal(goals, self.robot_radius, self.goal_radius, self.obstacles)

    def _on_request(self, msg: PoseArray) -> None:
        if self.fleet_key is not None:
            self.get_logger().warning(f"goal list on {GOALS_REQUEST} refused: a keyed fleet takes requests signed on "
                                      f"{signed_state.GOALS_REQUEST_SIGNED}", throttle_duration_sec=5.0)
            return
        try:
            goals = state.decode_points(msg, "goal")
        except state.StateRejected as error:
            self.get_logger().warning(f"goal list on {GOALS_REQUEST} refused: {error}")
            return
        self._take_request(goals, GOALS_REQUEST)

    def _on_signed_request(self, data: bytes) -> None:
        try:
            _, goals = signed_state.read_points(signed_state.GOALS_REQUEST_SIGNED, self.fleet_key, data,
                                                self.newer_stamps)
        except signed_state.StateRefused as refused:
            self.get_logger().warning(f"goal request refused ({refused.cause}): {refused}", throttle_duration_sec=5.0)
            return
        self._take_request(goals, signed_state.GOALS_REQUEST_SIGNED)

    def _take_request(self, goals: np.ndarray, topic: str) -> None:
        problem = self.problem(goals)
        if problem:
            self.get_logger().warning(f"goal list on {topic} refused: {problem}")
            return
        self._publish(goals, f"{len(goals)} goals from {topic}")

    def _repeat_signed(self) -> None:
        if self.signed_goals is not None:
            self.signed_pub.publish(self.signed_goals)

    def _publish(self, goals: np.ndarray, what: str) -> None:
        stamp = self.get_clock().now().to_msg()
        self.goals_pub.publish(state.encode_points(goals, stamp))
        if self.fleet_key is not None:
            self.signed_goals = signed_state.encode(signed_state.GOALS_SIGNED, self.fleet_key, stamp, goals)
            self.signed_pub.publish(self.signed_goals)
        self.published += 1
        self.get_logger().info(f"published {what} on {topics.GOALS}")


def _radius(value, name: str, from_file: float | None) -> float:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
        raise ValueError(f"parameter {name}: {value!r}, expected a number of m >= 0")
    return float(value) if value > 0 else (from_file if from_file is not None else 0.1)


def main(argv=None) -> int:
    """Entry point of `ros2 run gpg_ros goals_publisher`."""
    return runtime.run_node("goals_publisher", GoalsPublisher, (ValueError,), argv)


if __name__ == "__main__":
    sys.exit(main())
