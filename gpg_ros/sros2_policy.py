"""sros2_policy: an SROS2 access-control policy for a real fleet, from the runtime's topic table.

    python -m gpg_ros.sros2_policy --robots 8 [--fleet-key] > gpg_fleet.policy.xml
    ros2 security create_enclave keys /gpg/robot_0      # one per robot, and per node below
    ros2 security create_permission keys /gpg/robot_0 gpg_fleet.policy.xml

SROS2 (DDS Security) refuses a participant without a certificate of the fleet's
CA, and grants each enclave only the topics its policy names. This writes that
policy (the sros2 format, version 0.2.0: enclaves, profiles, topics and
services) for one enclave per robot computer, `/gpg/robot_<i>`, holding its
robot_agent node in namespace `/robot_<i>`: it may publish only its own robot's
topics (`cmd_vel`, `gpg/features`, ...) and read the neighbours' robot messages
(`/robot_*/gpg/...`) and the fleet's state. The simulator, the bridge nodes
(pose aggregator, goals publisher, markers), the operator's signing tool
(fleet_command) and a bag recorder each get an enclave under `/gpg/` too.

With `--fleet-key` the agents read the signed companions of the state topics
(gpg_msgs_py.signed_state) instead of the plain ones, so those are what the
policy lets them read. Every profile also holds what any rclpy node uses:
`/rosout`, `/parameter_events`, its parameter and type-description services, and
`/clock` to read. NODE_TOPICS below is the table; tests/test_sros2_policy.py
checks it against the topics and services real nodes create.

One process is one enclave: an agent host of the simulation (many robots in one
process) is not covered; SROS2 is for real installs, one agent per robot.
"""
from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from gpg_msgs_py import signed_state, topics
from gpg_ros.fleet_markers import DECISIONS
from gpg_ros.goals_publisher import GOALS_REQUEST

POLICY_VERSION = "0.2.0"
ENCLAVE_ROOT = "/gpg"
EVERY_ROBOT = "/robot_*"  # an sros2 topic expression (fnmatch): any robot's namespace
PARAMETER_SERVICES = ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
                      "set_parameters", "set_parameters_atomically", "get_type_description")


@dataclass(frozen=True)
class NodeTopics:
    """What one node publishes and subscribes to: absolute names, or names relative to its namespace."""
    publish: tuple[str, ...]
    subscribe: tuple[str, ...]


def _state_topics(keyed: bool) -> tuple[str, ...]:
    """The fleet state an agent reads: the signed companions in a keyed fleet, the plain topics in an open one."""
    if keyed:
        return (signed_state.POSES_SIGNED, signed_state.GOALS_SIGNED, signed_state.ESTOP_SIGNED,
                signed_state.OBSTACLES_SIGNED)
    return (topics.SWARM_POSES, topics.GOALS, topics.ESTOP, topics.OBSTACLES)


def node_topics(keyed: bool) -> dict[str, NodeTopics]:
    """node name -> its topics, for an open or a keyed fleet (the agent's are in its robot's namespace)."""
    robot_messages = (f"{EVERY_ROBOT}/{topics.FEATURES}", f"{EVERY_ROBOT}/{topics.ASSIGNMENT}")
    return {
        "robot_agent": NodeTopics(
            publish=(topics.CMD_VEL, topics.FEATURES, topics.ASSIGNMENT, topics.DIAGNOSTICS, topics.ROS_DIAGNOSTICS),
            subscribe=(topics.ODOM, *_state_topics(keyed), *robot_messages)),
        "sim_node": NodeTopics(
            publish=(topics.CLOCK, topics.SWARM_POSES, topics.GOALS, topics.OBSTACLES, topics.MARKERS, topics.STATUS,
                     topics.SCENARIO, topics.ROS_DIAGNOSTICS, f"{EVERY_ROBOT}/{topics.ODOM}",
                     *((signed_state.POSES_SIGNED, signed_state.GOALS_SIGNED, signed_state.OBSTACLES_SIGNED)
                       if keyed else ())),
            subscribe=(f"{EVERY_ROBOT}/{topics.CMD_VEL}",)),
        "pose_aggregator": NodeTopics(
            publish=(topics.SWARM_POSES, topics.ROS_DIAGNOSTICS, *((signed_state.POSES_SIGNED,) if keyed else ())),
            subscribe=(f"{EVERY_ROBOT}/{topics.ODOM}",)),
        "goals_publisher": NodeTopics(
            publish=(topics.GOALS, *((signed_state.GOALS_SIGNED,) if keyed else ())),
            subscribe=(GOALS_REQUEST, *((signed_state.GOALS_REQUEST_SIGNED,) if keyed else ()))),
        "fleet_markers": NodeTopics(
            publish=(DECISIONS,),
            subscribe=(topics.SWARM_POSES, topics.GOALS, f"{EVERY_ROBOT}/{topics.DIAGNOSTICS}")),
        "fleet_command": NodeTopics(
            publish=(signed_state.ESTOP_SIGNED, signed_state.GOALS_REQUEST_SIGNED, signed_state.OBSTACLES_SIGNED)
            if keyed else (topics.ESTOP, GOALS_REQUEST),
            subscribe=()),
        "recorder": NodeTopics(publish=(), subscribe=("/*",)),
    }


def _profile(parent: ET.Element, namespace: str, node: str, what: NodeTopics) -> None:
    profile = ET.SubElement(parent, "profile", ns=namespace, node=node)
    publish = (*what.publish, "/rosout", "/parameter_events")
    subscribe = (*what.subscribe, topics.CLOCK, "/parameter_events")
    for rule, names in (("publish", publish), ("subscribe", subscribe)):
        expressions = ET.SubElement(profile, "topics", {rule: "ALLOW"})
        for name in dict.fromkeys(names):
            ET.SubElement(expressions, "topic").text = name
    services = ET.SubElement(profile, "services", reply="ALLOW", request="ALLOW")
    for name in PARAMETER_SERVICES:
        ET.SubElement(services, "service").text = f"~{name}"


def fleet_policy(robots: int, keyed: bool) -> ET.ElementTree:
    """The policy of a fleet of `robots`: one enclave per robot, one per other node."""
    table = node_topics(keyed)
    policy = ET.Element("policy", version=POLICY_VERSION)
    enclaves = ET.SubElement(policy, "enclaves")
    for robot in range(robots):
        namespace = f"/{topics.robot_namespace(robot)}"
        enclave = ET.SubElement(enclaves, "enclave", path=f"{ENCLAVE_ROOT}/{topics.robot_namespace(robot)}")
        _profile(ET.SubElement(enclave, "profiles"), namespace, "robot_agent", table["robot_agent"])
    for node, what in table.items():
        if node != "robot_agent":
            enclave = ET.SubElement(enclaves, "enclave", path=f"{ENCLAVE_ROOT}/{node}")
            _profile(ET.SubElement(enclave, "profiles"), "/", node, what)
    ET.indent(policy)
    return ET.ElementTree(policy)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="sros2_policy", description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, required=True, help="robots in the fleet (robot_0 .. robot_<N-1>)")
    p.add_argument("--fleet-key", action="store_true", help="a keyed fleet: the agents read the signed state topics")
    args = p.parse_args(argv)
    if not 1 <= args.robots <= 10000:
        print(f"sros2_policy: error: --robots {args.robots}: expected 1 to 10000", file=sys.stderr)
        return 2
    tree = fleet_policy(args.robots, args.fleet_key)
    sys.stdout.write('<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(tree.getroot(), encoding="unicode")
                     + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
