"""Host several robot_agent nodes in one process (what gpg-swarm starts when N is large).

    python -m gpg_ros.agent_host --policy DIR --robots 0:50|3,8,9 [--lockstep] [--twist-stamped] [--param NAME=VALUE ...]

Each node is a full RobotAgent in namespace robot_<i>, with its own
subscriptions and publishers, but for the neighbours' feature and assignment topics: those the
process subscribes to once and shares (gpg_ros.topic_bus), one steady timer for every node's
alarms and assignment rounds (robot_agent.start_ticks), and /clock under
`--param use_sim_time=true`: the process subscribes once and every node's clock follows
it (`share_sim_clock`; the nodes' own use_sim_time parameter then reads false). Nodes of
one process share one DDS participant and one executor. `--param` values are parsed as
YAML (`hop_deadline=0.2`, `world_from_odom=[0, 0, 0]`).
"""
from __future__ import annotations

import argparse
import sys

import rclpy
import yaml
from rclpy.parameter import Parameter
from rclpy.time_source import TimeSource

from gpg_core.policy_folder import PolicyError
from gpg_msgs_py import runtime
from gpg_ros.robot_agent import RobotAgent, start_ticks


def robot_range(text: str) -> list[int]:
    """'0:50' -> 0..49; '7' -> [7]; '3,8,9' -> [3, 8, 9]."""
    if ":" in text:
        start, stop = (int(v) for v in text.split(":"))
        return list(range(start, stop))
    return [int(v) for v in text.split(",")]


def share_sim_clock(nodes) -> TimeSource:
    """One /clock subscription for the process, on the first node, that sets every node's clock (simulated
    time). rclpy subscribes each node under use_sim_time on its own: 50 agents at 10 ticks per 0.1 s step
    took 5000 /clock messages a second, each through a Python callback."""
    source = TimeSource()
    source.attach_node(nodes[0])  # (reads the node's use_sim_time, false: no subscription yet)
    source.ros_time_is_active = True  # subscribes /clock through nodes[0]
    for node in nodes:
        source.attach_clock(node.get_clock())
    return source


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="gpg_ros.agent_host", description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", required=True)
    parser.add_argument("--robots", required=True, type=robot_range, help="START:STOP robot ids")
    parser.add_argument("--lockstep", action="store_true")
    parser.add_argument("--twist-stamped", action="store_true")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    args, ros_args = parser.parse_known_args(argv)
    overrides = [Parameter("policy", value=args.policy), Parameter("lockstep", value=args.lockstep),
                 Parameter("twist_stamped", value=args.twist_stamped)]
    sim_time = False
    for item in args.param:
        name, _, value = item.partition("=")
        if name == "use_sim_time":  # one /clock subscription for all (share_sim_clock)
            sim_time = yaml.safe_load(value) is True
            continue
        overrides.append(Parameter(name, value=yaml.safe_load(value)))
    stop = runtime.init(ros_args)
    executor = runtime.make_executor()
    nodes = []
    try:
        for robot in args.robots:  # one feature and one assignment bus for the process (gpg_ros.topic_bus), on the
            node = RobotAgent(namespace=f"robot_{robot}",  # first node
                              parameter_overrides=overrides + [Parameter("robot_id", value=robot)],
                              buses=(nodes[0].feature_bus, nodes[0].assignment_bus) if nodes else None,
                              own_ticks=False)
            nodes.append(node)
            executor.add_node(node)
    except (PolicyError, ValueError) as error:
        print(f"agent_host: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    clock = share_sim_clock(nodes) if sim_time else None  # noqa: F841 (kept alive while the nodes spin)
    ticks = start_ticks(nodes[0], nodes)  # noqa: F841 (one timer ticks every agent's alarms and rounds; kept alive)
    runtime.spin_until(executor, stop, nodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
