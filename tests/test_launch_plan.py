"""What the launch files start (gpg_ros.launch_plan), and the real-fleet plan run as its processes over real DDS."""
import ast
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from gpg_ros import launch_plan
from gpg_ros.launch_plan import FleetError, agent_nodes, bridge_nodes, read_fleet, ros_arguments, simulation_nodes

ROOT = Path(__file__).resolve().parents[1]
SI = str(ROOT / "policies" / "single_integrator")
MODULES = {"robot_agent": "gpg_ros.robot_agent", "pose_aggregator": "gpg_ros.pose_aggregator",
           "goals_publisher": "gpg_ros.goals_publisher", "sim_node": "gpg_sim_node.sim_node"}


def test_the_example_fleet_gives_one_agent_per_robot_and_a_bridge_over_their_own_odometry():
    fleet = read_fleet(ROOT / "config" / "fleet.example.yaml")
    agents = agent_nodes(fleet)
    assert [a.namespace for a in agents] == ["robot_0", "robot_1"]
    assert agents[1].parameters["robot_id"] == 1 and agents[1].parameters["world_from_odom"] == [1.0, 0.0, 0.0]
    assert agents[0].parameters["policy"] == fleet["policy"] and agents[0].parameters["max_speed"] == 0.3
    assert dict(agents[0].remappings) == {"odom": "/tb3_0/odom", "cmd_vel": "/tb3_0/cmd_vel"}
    aggregator, goals = bridge_nodes(fleet)
    assert aggregator.parameters == {"robots": 2, "world_from_odom": [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                                     "odom_topics": ["/tb3_0/odom", "/tb3_1/odom"]}
    assert goals.parameters == {"goals_file": fleet["goals_file"]}
    sim = simulation_nodes("s.json", SI, 3, rate=0.5)
    assert [n.executable for n in sim] == ["sim_node"] + ["robot_agent"] * 3
    assert sim[0].parameters["rate"] == 0.5 and all(n.parameters["use_sim_time"] for n in sim[1:])


@pytest.mark.parametrize("change, message", [
    (lambda f: f.update(robot=[]), "unknown key 'robot' (did you mean 'robots'?)"),
    (lambda f: f["robots"][1].update(id=0), "robot ids [0, 0], expected each of 0 .. 1 once"),
    (lambda f: f["robots"][0].update(robot_radius=-0.1),
     "robot 0: parameter robot_radius: -0.1, expected a number > 0 (unset: the policy's)"),
    (lambda f: f["robots"][0].update(robot_radius=0),
     "robot 0: parameter robot_radius: 0, expected a number > 0 (unset: the policy's)"),
    (lambda f: f["parameters"].update(max_sped=0.3), "robot 0: unknown parameter 'max_sped' (did you mean max_speed?)"),
])
def test_a_bad_fleet_file_is_one_line(tmp_path, change, message):
    fleet = yaml.safe_load((ROOT / "config" / "fleet.example.yaml").read_text())
    change(fleet)
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(fleet))
    with pytest.raises(FleetError) as error:
        read_fleet(path)
    assert str(error.value) == f"{path}: {message}" or str(error.value).startswith(f"{path}: {message}")
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("launch_file", sorted((ROOT / "launch").glob("*.launch.py")))
def test_each_launch_file_parses_and_only_calls_the_plan(launch_file):
    tree = ast.parse(launch_file.read_text())
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    imported = [alias.name for node in tree.body if isinstance(node, ast.ImportFrom)
                and node.module == "gpg_ros.launch_plan" for alias in node.names]
    assert "launch_nodes" in imported and all(hasattr(launch_plan, name) for name in imported)


def test_the_real_fleet_plan_started_as_its_processes_drives_two_robots_from_their_odometry(ros_domain, tmp_path):
    """The agents and the bridge of a fleet file, started as the launch file would start them (ros2 run of each
    NodeSpec): the aggregator builds /swarm/poses from the bases' odometry, the goals publisher puts the goals
    out, and each agent commands its base on its remapped cmd_vel, toward its goal."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from ros_peer import RosPeer

    from gpg_core.scenario import Scenario, save_scenario
    from gpg_msgs_py import topics

    goals_file = save_scenario(Scenario("mission", np.array([[0.0, 0.0], [0.0, 1.0]]),
                                        np.array([[3.0, 0.0], [3.0, 1.0]])), tmp_path / "mission.yaml")
    fleet = {"policy": SI, "goals_file": str(goals_file), "parameters": {"lockstep": False},
             "robots": [{"id": i, "remappings": {"odom": f"/base_{i}/odom", "cmd_vel": f"/base_{i}/cmd_vel"},
                         "world_from_odom": [0.0, float(i), 0.0]} for i in range(2)]}
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(fleet))
    plan = read_fleet(path)
    processes = [subprocess.Popen([sys.executable, "-m", MODULES[spec.executable], *ros_arguments(spec)], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                 for spec in agent_nodes(plan) + bridge_nodes(plan)]
    peer = RosPeer(ros_domain, "bases")
    commands = {0: [], 1: []}
    try:
        node = peer.node
        odom = [node.create_publisher(Odometry, f"/base_{i}/odom", topics.STATE) for i in range(2)]
        for i in range(2):
            node.create_subscription(Twist, f"/base_{i}/cmd_vel", lambda m, i=i: commands[i].append(m.linear.x),
                                     topics.STATE)
        def driving() -> bool:  # each base commanded toward its goal at +x (an agent commands zero until it has
            # its poses and its plan, which takes longer on a loaded machine)
            return all(len(c) > 10 and np.median(c[-10:]) > 0.1 for c in commands.values())

        end = time.monotonic() + 60
        while time.monotonic() < end and not driving():
            for publisher in odom:  # both bases stand at their odometry frames' origins
                msg = Odometry()
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.pose.pose.orientation.w = 1.0
                publisher.publish(msg)
            peer.spin_for(0.05)
    finally:
        outputs = []
        for process in processes:
            process.send_signal(2)
        for process in processes:
            try:
                outputs.append(process.communicate(timeout=15)[0])
            except subprocess.TimeoutExpired:
                process.kill()
                outputs.append(process.communicate()[0])
        peer.close()
    assert all(len(c) > 10 for c in commands.values()), "\n".join(o[-1500:] for o in outputs)
    assert driving(), {i: c[-10:] for i, c in commands.items()}
    assert not any("Traceback" in o for o in outputs)
