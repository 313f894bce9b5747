"""What the launch files start, as plain data: the nodes of a fleet file, of its bridge, and of a simulation.

The launch files (launch/*.launch.py) need launch and launch_ros, which exist
only on a ROS 2 install, not as wheels; so their logic lives here, where it is
tested, and each launch file only turns these NodeSpecs into launch_ros Nodes.

A fleet file (config/fleet.example.yaml) is a mapping:

    policy: /opt/gpg/policies/single_integrator   # on every robot's computer
    parameters: {...}                             # robot_agent parameters shared by all
    goals_file: /opt/gpg/mission.yaml              # optional: the bridge's goals publisher
    robots:                                       # one entry per robot, ids 0 .. N-1
      - {id: 0, remappings: {odom: /tb3_0/odom, cmd_vel: /tb3_0/cmd_vel}, world_from_odom: [0, 0, 0], ...}

Every robot's parameters (shared, then its own) are checked by robot_agent's
rule (gpg_ros.agent_parameters) when the fleet file is read, so a mistake stops
the launch in one line instead of one traceback per robot.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gpg_core.scenario import unknown_key_error, yaml_error_text
from gpg_ros import agent_parameters

FLEET_KEYS = ("policy", "parameters", "goals_file", "robots")
ROBOT_KEYS = ("id", "remappings")  # and any robot_agent parameter


class FleetError(ValueError):
    """A fleet file that cannot be launched; str() says why in one line."""


@dataclass(frozen=True)
class NodeSpec:
    """One node to start: `ros2 run gpg_ros <executable>` in `namespace` with `parameters` and `remappings`."""

    executable: str
    name: str
    namespace: str = ""
    parameters: dict = field(default_factory=dict)
    remappings: tuple[tuple[str, str], ...] = ()


def read_fleet(path: str | Path) -> dict:
    """The fleet file at `path` (YAML), checked (see module docstring); FleetError in one line."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FleetError(f"{path}: no such fleet file")
    try:
        fleet = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise FleetError(f"{path}: not valid YAML ({yaml_error_text(error)})") from None
    if not isinstance(fleet, dict):
        raise FleetError(f"{path}: expected a mapping with 'policy' and 'robots'")
    problem = unknown_key_error(str(path), fleet, FLEET_KEYS)
    if problem:
        raise FleetError(problem)
    if not isinstance(fleet.get("policy"), str) or not fleet["policy"]:
        raise FleetError(f"{path}: 'policy' must name the policy folder on the robots' computers")
    robots = fleet.get("robots")
    if not isinstance(robots, list) or not robots or not all(isinstance(r, dict) for r in robots):
        raise FleetError(f"{path}: 'robots' must be a list of mappings, one per robot, each with its 'id'")
    ids = [robot.get("id") for robot in robots]
    whole = all(isinstance(i, int) and not isinstance(i, bool) for i in ids)
    if not whole or sorted(ids) != list(range(len(robots))):
        raise FleetError(f"{path}: robot ids {ids}, expected each of 0 .. {len(robots) - 1} once (the index in "
                         f"/swarm/poses)")
    for robot in robots:
        for name in list(fleet.get("parameters") or {}) + [k for k in robot if k not in ROBOT_KEYS]:
            if name not in agent_parameters.BY_NAME and not agent_parameters.passed_through(name):
                raise FleetError(f"{path}: robot {robot['id']}: {agent_parameters.unknown_name_error(name)}")
        try:
            values = {name: value for name, value in _agent_parameters(fleet, robot).items()
                      if name in agent_parameters.BY_NAME}
            agent_parameters.checked(values, given=values)
        except ValueError as error:
            raise FleetError(f"{path}: robot {robot['id']}: {error}") from None
    return fleet


def _agent_parameters(fleet: dict, robot: dict) -> dict:
    own = {key: value for key, value in robot.items() if key not in ROBOT_KEYS}
    return {**(fleet.get("parameters") or {}), **own, "policy": fleet["policy"], "robot_id": int(robot["id"])}


def agent_nodes(fleet: dict) -> list[NodeSpec]:
    """One robot_agent per robot of a checked fleet, in namespace robot_<id>."""
    return [NodeSpec("robot_agent", "robot_agent", f"robot_{int(robot['id'])}", _agent_parameters(fleet, robot),
                     tuple((str(a), str(b)) for a, b in (robot.get("remappings") or {}).items()))
            for robot in sorted(fleet["robots"], key=lambda r: int(r["id"]))]


def bridge_nodes(fleet: dict) -> list[NodeSpec]:
    """The real fleet's bridge: the pose aggregator over each robot's odometry (its remapped odom topic, its
    world_from_odom), and the goals publisher when the fleet names a goals_file."""
    robots = sorted(fleet["robots"], key=lambda r: int(r["id"]))
    shared = fleet.get("parameters") or {}
    frames = [float(v) for robot in robots for v in robot.get("world_from_odom", shared.get("world_from_odom",
                                                                                            [0.0, 0.0, 0.0]))]
    odom_topics = [str((robot.get("remappings") or {}).get("odom", f"/robot_{int(robot['id'])}/odom"))
                   for robot in robots]
    nodes = [NodeSpec("pose_aggregator", "pose_aggregator", "",
                      {"robots": len(robots), "world_from_odom": frames, "odom_topics": odom_topics})]
    if fleet.get("goals_file"):
        nodes.append(NodeSpec("goals_publisher", "goals_publisher", "", {"goals_file": str(fleet["goals_file"])}))
    return nodes


def simulation_nodes(scenario: str, policy: str, num_robots: int, rate: float = 1.0,
                     agent_parameters_: dict | None = None) -> list[NodeSpec]:
    """The simulator in real time at `rate` (simulated s per wall s) and one robot_agent per robot on its
    simulated clock, as gpg-swarm starts them (without its bag and laboratory)."""
    shared = {"policy": policy, "use_sim_time": True, "lockstep": False, **(agent_parameters_ or {})}
    nodes = [NodeSpec("sim_node", "sim_node", "", {"scenario": scenario, "policy": policy, "lockstep": False,
                                                  "rate": float(rate)})]
    nodes += [NodeSpec("robot_agent", "robot_agent", f"robot_{i}", dict(shared, robot_id=i)) for i in range(num_robots)]
    return nodes


def ros_arguments(node: NodeSpec) -> list[str]:
    """The node's `--ros-args` (name, namespace, remappings, parameters as YAML values), as ros2 run takes them."""
    import json

    args = ["--ros-args", "-r", f"__node:={node.name}"]
    if node.namespace:
        args += ["-r", f"__ns:=/{node.namespace}"]
    for source, target in node.remappings:
        args += ["-r", f"{source}:={target}"]
    for name, value in node.parameters.items():
        args += ["-p", f"{name}:={json.dumps(value)}"]
    return args


def launch_nodes(specs: list[NodeSpec]) -> list:
    """launch_ros Node actions of `specs` (for the launch files; launch_ros exists only on a ROS install)."""
    from launch_ros.actions import Node

    return [Node(package="gpg_ros", executable=spec.executable, name=spec.name, namespace=spec.namespace or None,
                 parameters=[spec.parameters], remappings=list(spec.remappings), output="screen") for spec in specs]
