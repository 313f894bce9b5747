"""robot_agent on its own over real DDS: real odometry with a unicycle robot, bad input, a missing policy."""
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseArray, TwistStamped, Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from gpg_core.drive import Frame2D  # noqa: E402
from gpg_msgs_py import features as wire  # noqa: E402
from gpg_msgs_py import state, topics  # noqa: E402
from ros_peer import RosPeer, stop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SI = str(ROOT / "policies" / "single_integrator")


def start_agent(*ros_args):
    return subprocess.Popen([sys.executable, "-m", "gpg_ros.robot_agent", "--ros-args", *ros_args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stamp_now(node):
    return node.get_clock().now().to_msg()


def robot_0_inputs(node):
    """Publishers of what robot_0's agent reads: its odometry, the swarm poses, the goal list."""
    return (node.create_publisher(Odometry, "/robot_0/odom", topics.STATE),
            node.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE),
            node.create_publisher(PoseArray, topics.GOALS, topics.LATCHED))


def publish_sensed(odom_pub, poses_pub, positions: np.ndarray, stamp) -> None:
    """robot_0's odometry (at its frame's origin, at rest) and the swarm poses `positions` [N, 2], both at `stamp`."""
    odom = Odometry()
    odom.header.stamp = stamp
    odom.pose.pose.orientation.w = 1.0
    odom_pub.publish(odom)
    poses_pub.publish(state.encode_points(positions, stamp))


def test_unicycle_robot_with_remapped_odometry_and_stamped_commands_reaches_its_goal(ros_domain):
    """A differential-drive robot node (not the simulator): odometry in its own frame on a remapped topic."""
    odom_frame = Frame2D(1.0, -0.5, 0.3)  # the odometry frame's pose in the world
    goal = np.array([2.0, 1.5])
    agent = start_agent("-r", "__ns:=/robot_0", "-r", "odom:=wheel/odometry", "-p", f"policy:={SI}",
                        "-p", "twist_stamped:=true", "-p", "drive_model:=unicycle", "-p", "lookahead:=0.1",
                        "-p", f"world_from_odom:=[{odom_frame.x}, {odom_frame.y}, {odom_frame.yaw}]")
    test = RosPeer(ros_domain, "diff_drive_robot")
    node = test.node
    x, y, theta = 0.0, 0.0, 1.0  # world pose of the axle, m and rad
    commands = []
    node.create_subscription(TwistStamped, "/robot_0/cmd_vel", lambda m: commands.append((m.twist.linear.x, m.twist.angular.z)),
                             topics.STATE)
    odom_pub = node.create_publisher(Odometry, "/robot_0/wheel/odometry", topics.STATE)
    poses_pub = node.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE)
    goals_pub = node.create_publisher(PoseArray, topics.GOALS, topics.LATCHED)
    goals_pub.publish(state.encode_points(goal[None]))
    inverse = np.array([[math.cos(odom_frame.yaw), math.sin(odom_frame.yaw)], [-math.sin(odom_frame.yaw), math.cos(odom_frame.yaw)]])
    try:
        test.wait_for_subscribers(odom_pub, poses_pub, goals_pub)
        end = time.monotonic() + 40
        v = omega = 0.0
        while time.monotonic() < end and np.hypot(x - goal[0], y - goal[1]) > 0.25:
            if commands:
                v, omega = commands[-1]
            dt = 0.02
            x, y, theta = x + v * math.cos(theta) * dt, y + v * math.sin(theta) * dt, theta + omega * dt
            p_odom = inverse @ (np.array([x, y]) - [odom_frame.x, odom_frame.y])
            msg = Odometry()
            msg.header.stamp = stamp_now(node)
            msg.pose.pose.position.x, msg.pose.pose.position.y = float(p_odom[0]), float(p_odom[1])
            q = state.yaw_to_quaternion(theta - odom_frame.yaw)
            msg.pose.pose.orientation.x, msg.pose.pose.orientation.y, msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = q
            msg.twist.twist.linear.x, msg.twist.twist.angular.z = v, omega
            odom_pub.publish(msg)
            poses_pub.publish(state.encode_points(np.array([[x, y]]), stamp_now(node)))
            test.spin_for(dt)
        distance = np.hypot(x - goal[0], y - goal[1])
    finally:
        output = stop(agent)
        test.close()
    assert commands, output
    assert distance <= 0.25, f"ended {distance:.2f} m from the goal\n{output[-2000:]}"


def test_bad_input_gives_one_clear_line_each_and_the_agent_keeps_running(ros_domain):
    agent = start_agent("-r", "__ns:=/robot_0", "-p", f"policy:={SI}", "-p", "hop_deadline:=0.05")
    test = RosPeer(ros_domain, "bad_input")
    node = test.node
    commands = []
    node.create_subscription(Twist, "/robot_0/cmd_vel", lambda m: commands.append(m), topics.STATE)
    odom_pub, poses_pub, goals_pub = robot_0_inputs(node)
    neighbour_pub = node.create_publisher(Float64MultiArray, topics.features_topic(1), topics.FEATURES_REALTIME)
    positions = np.array([[0.0, 0.0], [0.6, 0.0]])

    def publish_state(odom_x=0.0):
        msg = Odometry()
        msg.header.stamp = stamp_now(node)
        msg.pose.pose.position.x = odom_x
        msg.pose.pose.orientation.w = 1.0
        odom_pub.publish(msg)
        poses_pub.publish(state.encode_points(positions, stamp_now(node)))

    def phase(seconds, **kwargs):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            publish_state(**kwargs)
            test.spin_for(0.1)

    try:
        test.wait_for_subscribers(odom_pub, poses_pub, goals_pub)
        goals_pub.publish(state.encode_points(np.zeros((0, 2))))  # empty goal list
        phase(1.5)
        goals_pub.publish(state.encode_points(np.array([[3.0, 0.0], [0.6, 0.0]])))
        phase(1.5)
        bad_length = wire.encode(wire.FeatureMessage(1, 10**9, 0, 1, np.zeros(5)))
        bad_length.data[2] = 0.0  # step 0: not from the future
        unknown = wire.encode(wire.FeatureMessage(7, 0, 0, 1, np.zeros(18)))
        for _ in range(5):
            neighbour_pub.publish(bad_length)
            neighbour_pub.publish(unknown)
            phase(0.2)
        rng = np.random.default_rng(0)
        for _ in range(10):  # a flood of random messages, each of another length: one line per kind of problem
            for size in rng.integers(6, 60, size=20):
                flood = wire.encode(wire.FeatureMessage(1, 10**9, 0, 1, rng.normal(size=size)))
                flood.data[2] = 0.0
                neighbour_pub.publish(flood)
            phase(0.05)
        foreign = np.array([[5.0, 5.0], [6.0, 5.0], [7.0, 5.0]])  # another run's simulator on this domain
        for _ in range(5):
            poses_pub.publish(state.encode_points(foreign, stamp_now(node)))
            phase(0.1)
        phase(1.5, odom_x=float("nan"))
        before = len(commands)
        phase(2.0)
        after = len(commands)
    finally:
        output = stop(agent)
        test.close()
    lines = output.splitlines()
    expected = ["goal list is empty", "has 5 values, expected 18", "unknown sender robot_7",
                "ignoring swarm poses of 3 robots: this swarm has 2", "odometry with non-finite values"]
    for text in expected:
        assert sum(text in line for line in lines) == 1, f"{text!r} in\n{output[-3000:]}"
    assert sum("rejected a feature message" in line for line in lines) <= 3, output[-3000:]  # 200 in the flood
    assert "Traceback" not in output
    assert after > before, "the agent stopped publishing commands after bad input"


def test_a_keyed_agent_acts_only_on_what_carries_the_fleets_authenticator(ros_domain, tmp_path):
    """The fleet's poses, goals and obstacles come signed; an intruder without the key publishes unsigned,
    other-key and forged feature messages on a neighbour's topic, a goal list, an obstacle list and a latched
    e-stop on the standard topics (which a keyed agent does not read) and on their signed companions with its own
    key. All of it is refused, counted by cause in the step diagnostics with one WARN line per cause, and the agent
    goes on driving to the fleet's goal with the fleet's one obstacle."""
    import json

    from std_msgs.msg import Bool, String

    from gpg_msgs_py import signed_state
    from gpg_msgs_py.fleet_key import FleetKey

    key_path = tmp_path / "fleet.key"
    key_path.write_bytes(b"the fleet's own secret, 32 bytes")
    key_path.chmod(0o600)
    key, other = FleetKey.load(key_path), FleetKey(b"an intruder's key of 32 bytes...")
    agent = start_agent("-r", "__ns:=/robot_0", "-p", f"policy:={SI}", "-p", "hop_deadline:=0.05", "-p",
                        f"fleet_key:={key_path}")
    test = RosPeer(ros_domain, "fleet_and_intruder")
    node = test.node
    commands, diagnostics = [], []
    node.create_subscription(Twist, "/robot_0/cmd_vel", lambda m: commands.append(m.linear.x), topics.STATE)
    node.create_subscription(String, topics.robot_topic(0, topics.DIAGNOSTICS),
                             lambda m: diagnostics.append(json.loads(m.data)), topics.STATE)
    odom_pub = node.create_publisher(Odometry, "/robot_0/odom", topics.STATE)
    signed_poses = node.create_publisher(Float64MultiArray, signed_state.POSES_SIGNED, topics.STATE)
    signed_goals = node.create_publisher(Float64MultiArray, signed_state.GOALS_SIGNED, topics.LATCHED)
    forged_goals = node.create_publisher(PoseArray, topics.GOALS, topics.LATCHED)
    forged_estop = node.create_publisher(Bool, topics.ESTOP, topics.LATCHED)
    neighbour_pub = node.create_publisher(Float64MultiArray, topics.features_topic(1), topics.FEATURES_REALTIME)
    positions = np.array([[0.0, 0.0], [0.0, 2.0]])  # robot_1 sits on its goal, within reach, beside robot_0's path
    try:
        test.wait_for_subscribers(odom_pub, signed_poses, signed_goals)
        signed_goals.publish(signed_state.encode(signed_state.GOALS_SIGNED, key, stamp_now(node),
                                                 np.array([[1.5, 0.0], [0.0, 2.0]])))
        forged_goals.publish(state.encode_points(np.array([[-1.5, 0.0], [0.0, 2.0]])))
        forged_estop.publish(Bool(data=True))
        node.create_publisher(Float64MultiArray, signed_state.ESTOP_SIGNED, topics.LATCHED).publish(
            signed_state.encode(signed_state.ESTOP_SIGNED, other, stamp_now(node), [1.0]))
        signed_obstacles = node.create_publisher(Float64MultiArray, signed_state.OBSTACLES_SIGNED, topics.LATCHED)
        node.create_publisher(Float64MultiArray, topics.OBSTACLES, topics.LATCHED).publish(
            state.encode_obstacles(np.array([[1.5, 0.0, 0.8], [2.5, 1.0, 0.3], [2.5, -1.0, 0.3]])))
        node.create_publisher(Float64MultiArray, signed_state.OBSTACLES_SIGNED, topics.LATCHED).publish(
            signed_state.encode(signed_state.OBSTACLES_SIGNED, other, stamp_now(node),
                                [[1.5, 0.0, 0.8], [2.5, 1.0, 0.3]]))  # the intruder's, signed
        test.spin_for(0.5)
        signed_goals.publish(signed_state.encode(signed_state.GOALS_SIGNED, other, stamp_now(node),
                                                 np.array([[-1.5, 0.0], [0.0, 2.0]])))  # the intruder's, signed
        end = time.monotonic() + 6.0
        fleet_goals = np.array([[1.5, 0.0], [0.0, 2.0]])
        while time.monotonic() < end:
            stamp = stamp_now(node)
            signed_goals.publish(signed_state.encode(signed_state.GOALS_SIGNED, key, stamp, fleet_goals))  # as the
            # fleet's goals publisher and simulator repeat them (a latched reader keeps the newest message only)
            signed_obstacles.publish(signed_state.encode(signed_state.OBSTACLES_SIGNED, key, stamp,
                                                         [[0.0, 10.0, 0.5]]))  # the fleet's one obstacle, far away
            odom = Odometry()
            odom.header.stamp = stamp
            odom.pose.pose.orientation.w = 1.0
            odom_pub.publish(odom)
            signed_poses.publish(signed_state.encode(signed_state.POSES_SIGNED, key, stamp, positions))
            step = state.step_of(stamp, 0.1)
            vector = np.zeros(18)
            for data in (wire.encode_cdr(wire.FeatureMessage(1, step, 0, 1, vector)),
                         wire.encode_cdr(wire.FeatureMessage(1, step, 0, 1, vector), other),
                         wire.encode_cdr(wire.FeatureMessage(1, step, 0, 1, vector), key)[:-8]
                         + np.float64(1.0).tobytes()):  # its last value changed after signing
                neighbour_pub.publish(data)
            test.spin_for(0.1)
    finally:
        output = stop(agent)
        test.close()
    refused = diagnostics[-1].get("refused", {}) if diagnostics else {}
    assert min(refused.get(cause, 0) for cause in ("unsigned", "forged")) > 5, (refused, output[-2000:])
    assert refused.get("other fleet", 0) > 8, refused  # the features, the signed e-stop, goals, obstacles of another key
    lines = output.splitlines()
    for cause in ("without the fleet's authenticator", "signed with another key", "authenticator does not match"):
        on_topic = [line for line in lines if cause in line and "on robot_1's topic" in line]
        assert 1 <= len(on_topic) <= 2, (cause, output[-2000:])  # one line per cause and sender every 5 s
    assert "e-stop: commanding zero" not in output
    assert diagnostics[-1]["obstacles"] == 1, diagnostics[-1]  # the fleet's; neither of the intruder's lists
    # toward +x, the fleet's goal at (1.5, 0), never toward the intruder's at (-1.5, 0)
    assert len(commands) > 20 and min(commands[-10:]) > -0.2 and np.median(commands[-10:]) > 0.0, commands[-10:]
    assert "Traceback" not in output


def test_a_missing_policy_folder_is_one_clear_exit_message(ros_domain):
    result = subprocess.run([sys.executable, "-m", "gpg_ros.robot_agent", "--ros-args", "-p", "policy:=/no/such/policy"],
                            capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == "robot_agent: /no/such/policy: no such policy folder"


@pytest.mark.parametrize("parameter, message", [
    ("robot_radius:=-0.1", "parameter robot_radius: -0.1, expected a number > 0 (unset: the policy's)"),  # once:
    # the safety filter off
    ("robot_radius:=0.0", "parameter robot_radius: 0.0, expected a number > 0 (unset: the policy's)"),
    ("max_speed:=-1", "parameter max_speed: -1, expected a number >= 0"),
    ("hop_deadline:=abc", "parameter hop_deadline: 'abc', expected -1 (automatic) or a number > 0"),
    ("control_rate:=-5", "parameter control_rate: -5, expected 0 (automatic) or a number from 0.1 to 1000"),
    ("world_from_odom:=[1.0,2.0]", "parameter world_from_odom: [1.0, 2.0], expected three finite numbers"),
    ("max_sped:=1", "unknown parameter 'max_sped' (did you mean max_speed?)"),
])
def test_a_bad_parameter_is_refused_at_start_in_one_line(ros_domain, parameter, message):
    result = subprocess.run([sys.executable, "-m", "gpg_ros.robot_agent", "--ros-args", "-p", f"policy:={SI}",
                             "-p", "robot_id:=0", "-p", parameter], capture_output=True, text=True, cwd=ROOT,
                            timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == f"robot_agent: {message}" or result.stderr.strip().startswith(
        f"robot_agent: {message}"), result.stderr


def test_parameters_take_an_integer_as_a_float_and_ros2_param_set_follows_the_start_rule(ros_domain):
    """`-p max_speed:=1` is 1.0 m/s (rclpy read it as an integer and raised); a set refused at run time is
    refused with the rule's own words, and one that is taken acts."""
    from rclpy.parameter import Parameter

    from gpg_ros.robot_agent import RobotAgent

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        agent = RobotAgent(context=context, parameter_overrides=[
            Parameter("policy", value=SI), Parameter("robot_id", value=0), Parameter("max_speed", value=1)])
        assert agent.params["max_speed"] == 1.0 and isinstance(agent.params["max_speed"], float)
        refused = agent.set_parameters([Parameter("max_speed", value=-1.0)])[0]
        assert not refused.successful and refused.reason == "parameter max_speed: -1.0, expected a number >= 0"
        refused = agent.set_parameters([Parameter("shield", value=1)])[0]
        assert not refused.successful and "parameter shield: 1, expected a bool" in refused.reason
        read_only = agent.set_parameters([Parameter("robot_radius", value=0.2)])[0]
        assert not read_only.successful
        taken = agent.set_parameters([Parameter("max_speed", value=0.5)])[0]
        assert taken.successful and agent.v_max == 0.5
        agent.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_robot_agent_help_prints_every_parameter_with_its_type_default_and_rule():
    from gpg_ros.agent_parameters import TABLE

    result = subprocess.run([sys.executable, "-m", "gpg_ros.robot_agent", "--ros-args", "--help"],
                            capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 0 and "Traceback" not in result.stderr
    for parameter in TABLE:
        assert f"  {parameter.name}" in result.stdout
    assert "max_speed*" in result.stdout and "float, default 0.0 [m/s]" in result.stdout
    assert "allowed: a number >= 0" in result.stdout


def test_gpg_swarm_refuses_a_domain_where_another_run_is_live(ros_domain, tmp_path):
    """Two runs on one domain merged silently (one run's agents drove on the other's poses): a simulator's
    /clock already on the domain stops gpg-swarm in one line, before it starts its simulator, and leaves no
    bag."""
    from rosgraph_msgs.msg import Clock

    peer = RosPeer(ros_domain, "another_simulator")
    try:
        clock = peer.node.create_publisher(Clock, "/clock", topics.STATE)
        bag = tmp_path / "bag"
        run = subprocess.Popen([sys.executable, "-m", "gpg_ros.swarm", "--policy", SI, "--scenario",
                                str(ROOT / "scenarios" / "n20" / "F2-chevron-20.json"), "--bag", str(bag), "--quiet",
                                "--no-plots"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 60
        while run.poll() is None and time.monotonic() < end:
            clock.publish(Clock())
            peer.spin_for(0.05)
        if run.poll() is None:
            run.kill()
        _, stderr = run.communicate(timeout=15)
    finally:
        peer.close()
    assert run.returncode == 2 and "Traceback" not in stderr, stderr
    refusal = f"gpg-swarm: error: another run is live on ROS_DOMAIN_ID={ros_domain} (1 publisher of /clock)"
    lines = stderr.strip().splitlines()
    # one line when the first look sees the other run; on a loaded machine discovery can take longer, and the
    # second look (agents up, before the simulator) refuses after the agents' start-up lines
    assert lines[-1].startswith(refusal) and sum(line.startswith("gpg-swarm: error") for line in lines) == 1, lines
    assert not bag.exists()


@pytest.mark.parametrize("module", ["gpg_ros.robot_agent", "gpg_ros.swarm"])
def test_a_domain_id_dds_cannot_use_is_one_clear_exit_message(module):
    """Fast DDS fails past domain 232 with its own port error and nothing of ours."""
    args = ["--ros-args", "-p", f"policy:={SI}"] if module.endswith("agent") else [
        "--policy", SI, "--scenario", str(ROOT / "scenarios" / "n100" / "F2-ring-100.json"), "--bag", "/nonexistent/b"]
    result = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=ROOT,
                            timeout=60, env={**os.environ, "ROS_DOMAIN_ID": "240"})
    assert result.returncode == 2
    assert result.stderr.strip().endswith("ROS_DOMAIN_ID=240: expected a whole number from 0 to 232 "
                                          "(0-101 is the safe range on Linux)"), result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_node_overrides_keep_every_other_policy_setting():
    """The agent once rebuilt the config field by field and lost dock_radius: its lockstep run
    of the obstacle policy then parted from gpg-eval at the first robot to dock."""
    from gpg_core.policy_folder import load_policy
    from gpg_ros.robot_agent import _configured_policy

    policy = load_policy(ROOT / "policies" / "single_integrator_obstacles")
    configured = _configured_policy(policy, sense_radius=2.5, comm_radius=2.0, neighbours=4)
    assert (configured.config.observation.sense_radius, configured.config.comm_radius, configured.config.graph_k) == (2.5, 2.0, 4)
    unchanged = _configured_policy(policy, 0.0, 0.0, 0).config
    assert unchanged == policy.config and unchanged.dock_radius > 0 and unchanged.observation.detour_clearance > 0


def test_real_time_simulator_stops_a_robot_whose_command_expired(ros_domain, tmp_path):
    """One command, then silence (an agent that hung): the robot moves for about command_max_age,
    then holds still, as a robot base's cmd_vel watchdog would make it."""
    from gpg_core.scenario import Scenario, save_scenario

    scenario = save_scenario(Scenario("watchdog", starts=[[0.0, 0.0], [0.0, 2.0]], goals=[[9.0, 0.0], [9.0, 2.0]]),
                             tmp_path / "watchdog.json")
    sim = subprocess.Popen([sys.executable, "-m", "gpg_sim_node.sim_node", "--ros-args", "-p", f"scenario:={scenario}",
                            "-p", f"policy:={SI}", "-p", "lockstep:=false", "-p", "max_time:=30.0",
                            "-p", "wait_for_subscribers:=0", "-p", "command_max_age:=0.25"], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    test = RosPeer(ros_domain, "hung_agent")
    try:
        seen = []
        test.node.create_subscription(PoseArray, topics.SWARM_POSES, lambda m: seen.append(
            (time.monotonic(), state.decode_points(m)[0, 0])), topics.STATE)
        commands = [test.node.create_publisher(Twist, f"/robot_{i}/cmd_vel", topics.STATE) for i in range(2)]
        end = time.monotonic() + 30
        while not seen and time.monotonic() < end:
            test.spin_for(0.05)
        assert seen, "the simulator published no poses"
        command = Twist()
        command.linear.x = 1.0
        sent_at = time.monotonic()
        commands[0].publish(command)
        test.spin_for(2.0)
        after = [x for t, x in seen if t > sent_at + 1.0]
        moved = seen[-1][1]
        assert 0.1 <= moved <= 0.6, moved  # about command_max_age (+ a step) at 1 m/s, not 2 m
        assert after and max(after) - min(after) < 1e-9  # then held still
    finally:
        test.close()
        stop(sim)


def test_a_real_time_agent_behind_on_its_poses_accepts_neighbours_on_newer_ones_and_rejects_the_future(ros_domain):
    """An agent whose poses are 0.6 s old (a loaded host) hears a neighbour whose messages carry the clock's
    step, 6 steps past its own: those are taken, not rejected as from the future; a message a million steps
    ahead of the clock still is, in one line."""
    from gpg_core.policy_folder import load_policy
    from gpg_core.robot_controller import RobotController

    delayed = str(ROOT / "policies" / "single_integrator_delayed")
    size = RobotController(load_policy(delayed), 1).message_sizes[0]
    agent = start_agent("-r", "__ns:=/robot_0", "-p", f"policy:={delayed}")
    test = RosPeer(ros_domain, "behind")
    node = test.node
    odom_pub, poses_pub, goals_pub = robot_0_inputs(node)
    neighbour_pub = node.create_publisher(Float64MultiArray, topics.features_topic(1), topics.FEATURES_REALTIME)
    positions = np.array([[0.0, 0.0], [0.6, 0.0]])
    lag_ns = 600_000_000

    def tick(step_offset=0):
        now = node.get_clock().now()
        publish_sensed(odom_pub, poses_pub, positions, rclpy.time.Time(nanoseconds=now.nanoseconds - lag_ns).to_msg())
        clock_step = int(now.nanoseconds // 100_000_000)  # floor(t / dt), dt = 0.1 s
        neighbour_pub.publish(wire.encode(wire.FeatureMessage(1, clock_step + step_offset, 0, 1, np.zeros(size))))
        test.spin_for(0.1)

    try:
        test.wait_for_subscribers(odom_pub, poses_pub, goals_pub)
        goals_pub.publish(state.encode_points(np.array([[3.0, 0.0], [0.6, 0.0]])))
        end = time.monotonic() + 30
        while not neighbour_pub.get_subscription_count() and time.monotonic() < end:
            tick()  # (the agent follows robot 1 from its first step)
        assert neighbour_pub.get_subscription_count(), "the agent never followed its neighbour"
        for _ in range(20):
            tick()
        tick(step_offset=10**6)
        for _ in range(5):
            tick()
    finally:
        output = stop(agent)
        test.close()
    rejected = [line for line in output.splitlines() if "steps ahead" in line]
    assert len(rejected) == 1, output[-3000:]
    assert int(rejected[0].split(" steps ahead")[0].split()[-1]) > 10**5, rejected  # (the clock moves on meanwhile)
    assert "Traceback" not in output


def test_a_real_time_agent_whose_poses_stop_keeps_stepping_on_time_on_the_newest_it_has(ros_domain):
    """Real time, wall clock: poses every 0.1 s, then none for 0.6 s (lost on the way). The agent still takes
    each step due meanwhile, STALE_STEP_AFTER dt after it was due, on the newest poses it has: one step record
    each, their pose age growing by dt a step (the wake-up is a one-shot timer re-armed every step)."""
    import json

    from std_msgs.msg import String

    agent = start_agent("-r", "__ns:=/robot_0", "-p", f"policy:={SI}")
    test = RosPeer(ros_domain, "lossy_poses")
    node = test.node
    odom_pub, poses_pub, goals_pub = robot_0_inputs(node)
    records = []
    node.create_subscription(String, f"/robot_0/{topics.DIAGNOSTICS}", lambda m: records.append(json.loads(m.data)),
                             topics.STATE)

    def poses(count):
        for _ in range(count):
            publish_sensed(odom_pub, poses_pub, np.array([[0.0, 0.0], [2.0, 2.0]]), stamp_now(node))
            test.spin_for(0.1)

    try:
        test.wait_for_subscribers(odom_pub, poses_pub, goals_pub)
        goals_pub.publish(state.encode_points(np.array([[3.0, 0.0], [2.0, 2.0]])))
        end = time.monotonic() + 30
        while not records and time.monotonic() < end:
            poses(1)
        assert records, "the agent took no step"
        poses(10)
        last_with_poses = records[-1]["step"]
        test.spin_for(0.6)  # no poses
        gap = [r for r in records if r["step"] > last_with_poses]
        poses(3)
    finally:
        output = stop(agent)
        test.close()
    steps = [r["step"] for r in gap]
    assert steps == list(range(last_with_poses + 1, last_with_poses + 1 + len(steps))), steps
    assert len(steps) >= 4, (steps, output[-2000:])  # 5-6 due in 0.6 s (a loaded machine may run one late)
    ages = [r["pose_age_s"] for r in gap]
    assert ages[0] >= 0.1 and all(b - a > 0.05 for a, b in zip(ages, ages[1:])), ages
    assert "Traceback" not in output
