"""The real-fleet bridge over real DDS: the pose aggregator (odometry to /swarm/poses) and the goals publisher."""
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402

from gpg_core.scenario import Scenario, save_scenario  # noqa: E402
from gpg_msgs_py import state, topics  # noqa: E402
from gpg_ros.goals_publisher import GOALS_REQUEST  # noqa: E402
from ros_peer import RosPeer, odometry, stop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def start(module: str, *parameters: str) -> subprocess.Popen:
    args = [item for parameter in parameters for item in ("-p", parameter)]
    return subprocess.Popen([sys.executable, "-m", module, "--ros-args", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def test_the_pose_aggregator_maps_each_robots_odometry_into_the_world_and_reports_a_stale_robot(ros_domain):
    aggregator = start("gpg_ros.pose_aggregator", "robots:=2", "rate:=20.0", "stale_after:=0.3",
                       f"world_from_odom:=[0.0, 0.0, 0.0, 2.0, 1.0, {math.pi / 2}]")
    peer = RosPeer(ros_domain, "fleet")
    poses, diagnostics = [], []
    try:
        node = peer.node
        odom = [node.create_publisher(Odometry, f"/robot_{i}/odom", topics.STATE) for i in range(2)]
        node.create_subscription(PoseArray, topics.SWARM_POSES, lambda m: poses.append(state.decode_points(m)),
                                 topics.SENSOR)
        node.create_subscription(DiagnosticArray, topics.ROS_DIAGNOSTICS, diagnostics.append, topics.STATE)
        peer.wait_for_subscribers(*odom)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:  # robot 1 not heard yet: no poses
            odom[0].publish(odometry(1.0, 0.0, node.get_clock().now().to_msg()))
            peer.spin_for(0.05)
        before_all = len(poses)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            for publisher in odom:
                publisher.publish(odometry(1.0, 0.0, node.get_clock().now().to_msg()))
            peer.spin_for(0.05)
        fresh = len(poses)
        diagnostics.clear()
        end = time.monotonic() + 2.0
        while time.monotonic() < end:  # robot 1 falls silent
            odom[0].publish(odometry(1.0, 0.0, node.get_clock().now().to_msg()))
            peer.spin_for(0.05)
    finally:
        output = stop(aggregator)
        peer.close()
    assert before_all == 0, "poses went out before every robot was heard"
    assert fresh > 10 and len(poses) > fresh + 10, output
    # robot 1's odometry frame: at (2, 1), turned a quarter: its (1, 0) is the world's (2, 2)
    assert np.allclose(poses[-1], [[1.0, 0.0], [2.0, 2.0]], atol=1e-9), poses[-1]
    statuses = {s.name: s for array in diagnostics for s in array.status}
    assert statuses["robot_1: pose"].level == b"\x01" and "old" in statuses["robot_1: pose"].message
    assert statuses["robot_0: pose"].level == b"\x00"
    assert sum("robot_1: odometry" in line and "its last pose stands in" in line for line in output.splitlines()) == 1


def test_the_goals_publisher_publishes_the_file_then_each_checked_request(ros_domain, tmp_path):
    scenario = Scenario("mission", np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 2.0], [1.0, 2.0]]))
    publisher = start("gpg_ros.goals_publisher", f"goals_file:={save_scenario(scenario, tmp_path / 'mission.yaml')}")
    peer = RosPeer(ros_domain, "operator")
    lists = []
    try:
        node = peer.node
        node.create_subscription(PoseArray, topics.GOALS, lambda m: lists.append(state.decode_points(m)),
                                 topics.LATCHED)
        request = node.create_publisher(PoseArray, GOALS_REQUEST, topics.LATCHED)
        end = time.monotonic() + 30
        while not lists and time.monotonic() < end:
            peer.spin_for(0.05)
        peer.wait_for_subscribers(request)
        request.publish(state.encode_points(np.array([[3.0, 3.0], [3.0, 3.0]])))  # two goals at one point
        peer.spin_for(1.0)
        request.publish(state.encode_points(np.array([[5.0, 0.0], [6.0, 0.0]])))
        end = time.monotonic() + 10
        while len(lists) < 2 and time.monotonic() < end:
            peer.spin_for(0.05)
        peer.spin_for(0.3)
    finally:
        output = stop(publisher)
        peer.close()
    assert len(lists) == 2, (lists, output)
    assert np.allclose(lists[0], scenario.goals) and np.allclose(lists[1], [[5.0, 0.0], [6.0, 0.0]])
    assert sum(f"goal list on {GOALS_REQUEST} refused: goals 0 and 1 are 0.000 m apart" in line
               for line in output.splitlines()) == 1, output
    assert "Traceback" not in output


def test_the_bridge_nodes_and_the_simulator_refuse_bad_parameters_in_one_line(ros_domain, tmp_path):
    for module, parameters, message in [
        ("gpg_ros.pose_aggregator", ["robots:=2", "world_from_odom:=[1.0, 2.0]"],
         "pose_aggregator: parameter world_from_odom: 2 values, expected 3 finite numbers (x, y, yaw) per robot: 6"),
        ("gpg_ros.pose_aggregator", ["robots:=0"], "pose_aggregator: parameter robots: 0, expected a whole number >= 1"),
        ("gpg_ros.goals_publisher", [f"goals_file:={tmp_path / 'none.yaml'}"],
         f"goals_publisher: {tmp_path / 'none.yaml'}: no such goal file"),
        ("gpg_sim_node.sim_node", ["rate:=-1"], "sim_node: parameter rate: -1, expected a number from 0.01 to 100"),
        ("gpg_sim_node.sim_node", ["rat:=1.0"], "sim_node: unknown parameter 'rat' (did you mean rate?); sim_node --help "
                                                "lists them"),
    ]:
        args = [item for parameter in parameters for item in ("-p", parameter)]
        result = subprocess.run([sys.executable, "-m", module, "--ros-args", *args], capture_output=True, text=True,
                                cwd=ROOT, timeout=60)
        assert result.returncode == 2 and result.stderr.strip() == message, result.stderr


def test_a_run_driven_only_through_the_bridge_covers_each_goal_list(ros_domain, tmp_path):
    """gpg-swarm --bridge: the simulator publishes odometry only, /swarm/poses comes from the pose aggregator,
    the goals and a goal change mid-run from the goals publisher (sent on /swarm/goals_request at its time)."""
    starts = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    scenario = Scenario("bridge-4", starts, starts + [0.0, 2.0], goal_changes=[(6.0, starts + [0.0, -1.0])])
    scenario_file = save_scenario(scenario, tmp_path / "bridge-4.json")
    result = subprocess.run([sys.executable, "-m", "gpg_ros.swarm", "--policy", str(ROOT / "policies" / "single_integrator"),
                             "--scenario", str(scenario_file), "--bag", str(tmp_path / "bag"), "--bridge", "--rate",
                             "2", "--max-time", "16", "--no-plots", "--quiet"], cwd=ROOT, capture_output=True,
                            text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    rows = {line.split("|")[1].strip(): line for line in result.stdout.splitlines() if line.startswith("| bridge-4")}
    assert "| 1.000 |" in rows["bridge-4 list 0 (from 0 s)"] and "| 1.000 |" in rows["bridge-4 list 1 (from 6 s)"]
    assert rows["bridge-4"].split("|")[7].strip() == "0"  # collisions


def test_sim_node_help_prints_its_parameter_table():
    result = subprocess.run([sys.executable, "-m", "gpg_sim_node.sim_node", "--ros-args", "--help"],
                            capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 0 and "  rate " in result.stdout and "allowed: a number from 0.01 to 100" in result.stdout


def test_fleet_markers_draw_each_robots_goal_and_its_graph_neighbours(ros_domain):
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from gpg_ros.fleet_markers import DECISIONS

    markers_node = start("gpg_ros.fleet_markers", "rate:=10.0")
    peer = RosPeer(ros_domain, "fleet")
    received = []
    try:
        node = peer.node
        poses = node.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE)
        goals = node.create_publisher(PoseArray, topics.GOALS, topics.LATCHED)
        diagnostics = [node.create_publisher(String, topics.robot_topic(i, topics.DIAGNOSTICS), topics.STATE)
                       for i in range(2)]
        node.create_subscription(MarkerArray, DECISIONS, received.append, topics.STATE)
        goals.publish(state.encode_points(np.array([[0.0, 3.0], [1.0, 3.0]])))
        end = time.monotonic() + 30
        done = False
        while time.monotonic() < end and not done:
            poses.publish(state.encode_points(np.array([[0.0, 0.0], [1.0, 0.0]])))
            diagnostics[0].publish(String(data='{"robot": 0, "goal": 1, "neighbours": [1]}'))
            diagnostics[1].publish(String(data='{"robot": 1, "goal": -1, "neighbours": [0]}'))  # a spare
            peer.spin_for(0.1)
            done = bool(received) and len(received[-1].markers[0].points) == 2
    finally:
        output = stop(markers_node)
        peer.close()
    assert done, output
    assignment, graph = received[-1].markers
    assert [(p.x, p.y) for p in assignment.points] == [(0.0, 0.0), (1.0, 3.0)]  # robot 0 to goal 1; robot 1 none
    assert [(p.x, p.y) for p in graph.points] == [(0.0, 0.0), (1.0, 0.0)]  # one edge for the pair


def test_the_rviz_config_shows_the_runs_topics_in_the_world_frame():
    import yaml

    from gpg_ros.fleet_markers import DECISIONS

    view = yaml.safe_load((ROOT / "config" / "gpg.rviz").read_text())["Visualization Manager"]
    shown = {d["Topic"]["Value"] for d in view["Displays"] if "Topic" in d}
    assert shown == {topics.MARKERS, DECISIONS, topics.SWARM_POSES, topics.GOALS}
    assert view["Global Options"]["Fixed Frame"] == state.WORLD_FRAME


def heard_from_fleet_command(domain: int, topic: str, qos, key_path, *command, hold: float = 3.0) -> list[bytes]:
    """Run `fleet_command --fleet-key KEY --hold HOLD COMMAND...` to its end (exit 0 asserted) while a peer of
    the test's own takes what it publishes on `topic`: the raw messages, in order."""
    from std_msgs.msg import Float64MultiArray

    peer = RosPeer(domain, "robot")
    heard = []
    try:
        peer.node.create_subscription(Float64MultiArray, topic, heard.append, qos, raw=True)
        process = subprocess.Popen([sys.executable, "-m", "gpg_ros.fleet_command", "--fleet-key", str(key_path),
                                    "--hold", str(hold), *command], stderr=subprocess.PIPE, text=True, cwd=ROOT)
        end = time.monotonic() + 30
        while process.poll() is None and time.monotonic() < end:
            peer.spin_for(0.05)
        _, stderr = process.communicate(timeout=15)
    finally:
        peer.close()
    assert process.returncode == 0, stderr
    return heard


def test_fleet_command_publishes_a_signed_estop_and_refuses_an_open_key_file(ros_domain, tmp_path):
    from gpg_msgs_py import signed_state
    from gpg_msgs_py.fleet_key import FleetKey

    key_path = tmp_path / "fleet.key"
    key_path.write_bytes(b"the fleet's own secret, 32 bytes")
    key_path.chmod(0o644)
    refused = subprocess.run([sys.executable, "-m", "gpg_ros.fleet_command", "--fleet-key", str(key_path), "estop",
                              "on"], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert refused.returncode == 2 and refused.stderr.strip() == (
        f"fleet_command: error: {key_path}: the fleet key is readable by others than its owner (mode 644); "
        f"chmod 600 {key_path}")
    key_path.chmod(0o600)
    # held 5 s: under a loaded suite the peer and fleet_command once did not match within the default 3 s
    heard = heard_from_fleet_command(ros_domain, signed_state.ESTOP_SIGNED, topics.LATCHED, key_path, "estop", "on",
                                     hold=5.0)
    assert heard and signed_state.decode(signed_state.ESTOP_SIGNED, FleetKey.load(key_path), heard[-1])[1][0] == 1.0


def test_fleet_command_publishes_a_scenarios_obstacles_signed_and_repeats_them(ros_domain, tmp_path):
    from gpg_msgs_py import signed_state
    from gpg_msgs_py.fleet_key import FleetKey

    key_path = tmp_path / "fleet.key"
    key_path.write_bytes(b"the fleet's own secret, 32 bytes")
    key_path.chmod(0o600)
    missing = subprocess.run([sys.executable, "-m", "gpg_ros.fleet_command", "--fleet-key", str(key_path),
                              "obstacles", str(tmp_path / "none.yaml")], capture_output=True, text=True, cwd=ROOT,
                             timeout=60)
    assert missing.returncode == 2 and missing.stderr.strip() == (
        f"fleet_command: error: {tmp_path / 'none.yaml'}: no such goal file")
    scenario = save_scenario(Scenario("two-disks", starts=[[0.0, 0.0]], goals=[[4.0, 0.0]],
                                      obstacles=[[2.0, 1.0, 0.5], [2.0, -1.0, 0.3]]), tmp_path / "disks.json")
    heard = heard_from_fleet_command(ros_domain, signed_state.OBSTACLES_SIGNED, topics.SIGNED_LATCHED, key_path,
                                     "obstacles", str(scenario), hold=6.0)
    assert len(heard) >= 2, len(heard)  # repeated every second while it holds (a latched reader keeps the
    # newest only); 6 s, as discovery on a loaded machine can take a few
    newer = signed_state.NewerStamps()
    for data in heard:  # the same signed list each time
        _, disks = signed_state.read_obstacles(FleetKey.load(key_path), data, newer)
        assert disks.tolist() == [[2.0, 1.0, 0.5], [2.0, -1.0, 0.3]]
