"""robot_agent's parameters: one table (gpg_msgs_py.parameters), declared from it, checked by it at start and in
`ros2 param set`, printed by `robot_agent --help`.

The same check runs on the values the node starts with and on every
`ros2 param set`, so a value refused at run time is refused at start too (a
negative robot_radius once switched the safety filter off; a negative max_speed
silently meant the policy's). A robot_radius given must be > 0: its default 0
stands for the policy's, never for a distance the safety filter keeps.
"""
from __future__ import annotations

from gpg_core.straight_controller import CONTROLLERS
from gpg_msgs_py import parameters, topics
from gpg_msgs_py.parameters import NodeParameter, one_of, passed_through, table_of, topic_name

DRIVE_MODELS = ("holonomic", "unicycle")

_AT_LEAST_0 = ("a number >= 0", lambda v: v >= 0)
_AUTO_OR_POSITIVE = ("-1 (automatic) or a number > 0", lambda v: v == -1 or v > 0)
_TOPIC = ("a valid ROS topic name", topic_name)

TABLE = table_of([
    ("robot_id", -1, "", "index of this robot in /swarm/poses; -1: from the namespace robot_<i>",
     ("-1 or a whole number >= 0", lambda v: v >= -1)),
    ("policy", "", "", "policy folder (policy.json + weights.npz)"),
    ("controller", "policy", "", "policy: the trained filter; straight: the hand-written controller (straight at "
                                 "the held goal) with the policy's assignment, final approach and safety filter",
     one_of(CONTROLLERS)),
    ("lockstep", False, "", "start a step when poses and odometry of the same stamp have arrived (simulation)"),
    ("control_rate", 0.0, "Hz", "rate of the real-time control loop; 0: 1 / the policy's dt",
     ("0 (automatic) or a number from 0.1 to 1000", lambda v: v == 0 or 0.1 <= v <= 1000)),
    ("odom_topic", topics.ODOM, "", "own odometry, nav_msgs/Odometry", _TOPIC),
    ("cmd_vel_topic", topics.CMD_VEL, "", "velocity command output", _TOPIC),
    ("poses_topic", topics.SWARM_POSES, "", "swarm poses, geometry_msgs/PoseArray, index = robot id (keyed: "
     "/swarm/poses_signed)", _TOPIC),
    ("goals_topic", topics.GOALS, "", "goal list, geometry_msgs/PoseArray (keyed: /swarm/goals_signed)", _TOPIC),
    ("obstacles_topic", topics.OBSTACLES, "", "obstacle disks, std_msgs/Float64MultiArray rows (x, y, r) (keyed: "
     "/obstacles_signed)", _TOPIC),
    ("twist_stamped", False, "", "publish geometry_msgs/TwistStamped instead of Twist"),
    ("sense_radius", 0.0, "m", "robots and obstacles farther away are ignored; 0: the policy's", _AT_LEAST_0),
    ("comm_radius", 0.0, "m", "graph neighbours are at most this far; 0: the policy's", _AT_LEAST_0),
    ("neighbours", 0, "", "graph neighbours k; 0: the policy's", ("a whole number >= 0", lambda v: v >= 0)),
    ("hop_deadline", -1.0, "s", "how long a round waits for its neighbours before leaving the missing ones out; "
                                "-1: 0.5 s in lockstep, dt / 4 in real time (a longer wait ages the poses the "
                                "command answers, which widens the safety margin)", _AUTO_OR_POSITIVE),
    ("world_from_odom", [0.0, 0.0, 0.0], "m, m, rad", "pose (x, y, yaw) of the odometry frame in the world frame",
     ("three finite numbers [x, y, yaw]", None)),
    ("drive_model", "holonomic", "", "holonomic (Twist x, y) or unicycle (look-ahead point: Twist v, omega)",
     one_of(DRIVE_MODELS)),
    ("lookahead", 0.1, "m", "distance ahead of the axle of the point a unicycle robot steers",
     ("a number > 0", lambda v: v > 0)),
    ("max_speed", 0.0, "m/s", "command limit; 0: the policy's v_max", _AT_LEAST_0, {"runtime": True}),
    ("max_angular_speed", 2.0, "rad/s", "command limit of the unicycle model", ("a number > 0", lambda v: v > 0)),
    ("robot_radius", 0.0, "m", "half the distance the safety filter keeps between robot centres; unset: the "
                               "policy's", ("a number > 0 (unset: the policy's)", lambda v: v >= 0)),
    ("safety_margin", -1.0, "m", "added to robot_radius in the safety filter, for commands that act on poses a "
                                 "step old; -1: 0 in lockstep, v_max (dt / 2 + the poses' age) in real time",
     ("-1 (automatic) or a number >= 0", lambda v: v == -1 or v >= 0)),
    ("shield", True, "", "apply the decentralised safety filter", None, {"runtime": True}),
    ("receive_delay", 0.0, "s", "node-clock time every poses, odometry and feature message is held before it is "
                                "used", ("a number from 0 to 10", lambda v: 0 <= v <= 10)),
    ("receive_jitter", 0.0, "s", "half-width of the uniform jitter on receive_delay (at most receive_delay)",
     ("a number from 0 to 10", lambda v: 0 <= v <= 10)),
    ("drop_features", 0.0, "", "probability with which each received feature and assignment message is lost "
                               "(seeded, for tests)", ("a number from 0 to 1", lambda v: 0 <= v <= 1)),
    ("drop_seed", 0, "", "seed of drop_features and of the delay jitter", ("a whole number >= 0", lambda v: v >= 0)),
    ("approach_gain", -1.0, "", "share of the gap to the goal the final approach closes per step; -1: 1 in "
                                "lockstep (as gpg-eval), 0.5 in real time, where the robot's own odometry can be a "
                                "step old and the full step overshoots (gpg_core.docking)",
     ("-1 (automatic) or a number in (0, 1]", lambda v: v == -1 or 0 < v <= 1)),
    ("fleet_key", "", "", "file of the fleet's shared secret (owner-only): messages of robots without its "
                          "authenticator are refused and counted; '': an open fleet (a warning says so)"),
    ("feature_repeats", 0, "", "times each feature message is published (best-effort links lose each copy "
                               "independently); 0: 1 in lockstep, 2 in real time",
     ("a whole number from 0 to 10", lambda v: 0 <= v <= 10)),
])
BY_NAME: dict[str, NodeParameter] = {parameter.name: parameter for parameter in TABLE}
GIVEN_POSITIVE = ("robot_radius",)  # 0 is their default (the policy's), never a value to give: the safety filter
# with robot_radius 0 keeps no distance at all
__all__ = ["BY_NAME", "DRIVE_MODELS", "TABLE", "checked", "help_text", "passed_through", "unknown_name_error",
           "unknown_names"]


def unknown_names(names) -> list[str]:
    """The names among `names` that are neither robot_agent's nor rclpy's own."""
    return parameters.unknown_names(BY_NAME, names)


def unknown_name_error(name: str) -> str:
    """One line for a parameter name robot_agent does not have, with the nearest it has."""
    return parameters.unknown_name_error("robot_agent", BY_NAME, name)


def checked(values: dict, given=()) -> dict:
    """Every parameter of `values` (name -> value, all of the table) checked, the names `given` by the user held
    to their stricter rule (GIVEN_POSITIVE: > 0), and the rules that tie two (receive_jitter <= receive_delay);
    ValueError with one line on the first that fails."""
    result = {name: BY_NAME[name].check(value) for name, value in values.items()}
    for name in GIVEN_POSITIVE:
        if name in given and name in result and not result[name] > 0:
            raise ValueError(f"parameter {name}: {values[name]!r}, expected {BY_NAME[name].expected}")
    if result.get("receive_jitter", 0.0) > result.get("receive_delay", 0.0):
        raise ValueError(f"parameter receive_jitter: {result['receive_jitter']!r}, expected at most receive_delay "
                         f"({result['receive_delay']!r} s)")
    return result


def help_text() -> str:
    """The table for `robot_agent --help`."""
    return parameters.help_text(TABLE, "ros2 run gpg_ros robot_agent --ros-args -p policy:=DIR [-p NAME:=VALUE ...] "
                                       "[-r __ns:=/robot_<i>]",
                                "One robot's decentralised controller (ARCHITECTURE.md).")
