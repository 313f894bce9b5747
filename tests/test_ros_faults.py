"""Behaviour a robot owner relies on, over real DDS: the e-stop, zero on exit, deadlines in simulated
time, a killed agent reported by name."""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseArray, Twist, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402

from gpg_msgs_py import state, topics  # noqa: E402
from ros_peer import RosPeer, odometry, stop  # noqa: E402
from test_ros_agent import start_agent  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SI = str(ROOT / "policies" / "single_integrator")


def test_estop_commands_zero_within_one_control_period_release_resumes_and_exit_sends_zero(ros_domain):
    agent = start_agent("-r", "__ns:=/robot_0", "-p", f"policy:={SI}")
    test = RosPeer(ros_domain, "operator")
    node = test.node
    commands = []  # (wall time, speed)
    node.create_subscription(Twist, "/robot_0/cmd_vel", lambda m: commands.append(
        (time.monotonic(), float(np.hypot(m.linear.x, m.linear.y)))), topics.STATE)
    odom_pub = node.create_publisher(Odometry, "/robot_0/odom", topics.STATE)
    poses_pub = node.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE)
    goals_pub = node.create_publisher(PoseArray, topics.GOALS, topics.LATCHED)
    estop_pub = node.create_publisher(Bool, topics.ESTOP, topics.LATCHED)

    def drive(seconds: float) -> None:  # a robot standing at the origin, poses and odometry at 10 Hz
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            stamp = node.get_clock().now().to_msg()
            odom_pub.publish(odometry(0.0, 0.0, stamp))
            poses_pub.publish(state.encode_points(np.zeros((1, 2)), stamp))
            test.spin_for(0.1)

    try:
        test.wait_for_subscribers(odom_pub, poses_pub, goals_pub, estop_pub)
        goals_pub.publish(state.encode_points(np.array([[5.0, 0.0]])))
        drive(2.0)
        asserted = time.monotonic()
        estop_pub.publish(Bool(data=True))
        drive(2.0)
        released = time.monotonic()
        estop_pub.publish(Bool(data=False))
        drive(2.0)
        before_exit = len(commands)
    finally:
        output = stop(agent)
        test.spin_for(0.5)
        test.close()
    moving = [v for t, v in commands if t < asserted]
    held = [v for t, v in commands if asserted + 0.15 < t < released]
    resumed = [v for t, v in commands if released + 0.3 < t]
    assert moving and max(moving) > 0.3, output[-2000:]
    assert held and max(held) == 0.0, f"commands while the e-stop held: {held}"
    assert resumed and max(resumed) > 0.3, "the robot did not resume after the e-stop was released"
    assert len(commands) > before_exit and commands[-1][1] == 0.0, "no zero command on exit"


def test_hop_deadlines_are_simulated_seconds_under_use_sim_time(ros_domain):
    """Robot 0 with a neighbour that never sends features: each of its 2 rounds waits hop_deadline
    (0.05 s) of simulated time, so its command comes at least 0.1 s of simulated time after the poses. The
    test's clock runs at about 0.2 x real time: deadlines on the wall clock would answer after about 0.02 s of
    simulated time. Measured on the test's own clock, so a loaded machine (slower ticks) changes nothing."""
    agent = start_agent("-r", "__ns:=/robot_0", "-p", f"policy:={SI}", "-p", "use_sim_time:=true",
                        "-p", "hop_deadline:=0.05", "-p", "twist_stamped:=true")
    test = RosPeer(ros_domain, "slow_clock")
    node = test.node
    now = [0.0]  # the simulated time the test's clock last published (s)
    arrivals = {}  # stamp of the poses a command answers (s) -> simulated time it arrived
    node.create_subscription(TwistStamped, "/robot_0/cmd_vel", lambda m: arrivals.setdefault(
        round(state.stamp_to_seconds(m.header.stamp), 6), now[0]), topics.STATE)
    clock_pub = node.create_publisher(Clock, topics.CLOCK, topics.STATE)
    odom_pub = node.create_publisher(Odometry, "/robot_0/odom", topics.STATE)
    poses_pub = node.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE)
    goals_pub = node.create_publisher(PoseArray, topics.GOALS, topics.LATCHED)
    positions = np.array([[0.0, 0.0], [0.6, 0.0]])
    sent = []  # stamps of the poses (s)

    def tick(t: float) -> None:
        now[0] = t
        clock_pub.publish(Clock(clock=state.seconds_to_stamp(t)))

    try:
        test.wait_for_subscribers(odom_pub, poses_pub, goals_pub, clock_pub)
        goals_pub.publish(state.encode_points(np.array([[5.0, 0.0], [0.6, 0.0]])))
        for step in range(10):
            stamp = state.seconds_to_stamp(step * 0.1)
            tick(step * 0.1)
            odom_pub.publish(odometry(0.0, 0.0, stamp))
            poses_pub.publish(state.encode_points(positions, stamp))
            sent.append(round(step * 0.1, 6))
            for k in range(1, 51):  # 0.1 s of simulated time in 2 ms ticks, one every 10 ms of wall time
                test.spin_for(0.01)
                tick(step * 0.1 + k * 0.002)
        test.spin_for(1.0)
    finally:
        output = stop(agent)
        test.close()
    delays = [arrivals[t] - t for t in sent[2:] if t in arrivals]  # the first steps: discovery
    assert len(delays) >= 4, output[-2000:]
    assert 0.095 <= float(np.median(delays)) < 0.5, f"command delays {delays} s of simulated time" + output[-3000:]


def test_a_killed_agent_is_reported_by_name_and_the_bag_survives(tmp_path, ros_domain):
    from gpg_core.formations import formation_scenario
    from gpg_core.scenario import save_scenario
    from gpg_ros.bag_analysis import read_bag

    scenario = save_scenario(formation_scenario("ring", 6, "F1"), tmp_path / "ring6.json")
    bag = tmp_path / "kill_bag"
    result = subprocess.run([sys.executable, "-m", "gpg_ros.swarm", "--policy", SI, "--scenario", str(scenario),
                             "--bag", str(bag), "--max-time", "8", "--kill", "2:1.0", "--quiet", "--no-plots"],
                            capture_output=True, text=True, cwd=ROOT, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "robot_2 killed" in result.stdout
    assert "robot_2: no commands from" in result.stderr and "killed by --kill at 1.0 s" in result.stderr
    bag_run = read_bag(bag)
    assert bag_run.run.metrics["collisions"] == 0
    assert bag_run.base_levels[2][-1][1] == 2  # the simulator's watchdog holds it: ERROR
    # the others' commands keep arriving: not held (WARN, a command that expired in the last period, is what a
    # loaded machine gives now and then)
    assert all(levels[-1][1] < 2 for robot, levels in bag_run.base_levels.items() if robot != 2), bag_run.base_levels
    killed_at = bag_run.last_step[2] * 0.1
    assert 0.8 <= killed_at <= 1.3, killed_at
    # robot 2 stands still away from its uncovered goal to the end, but its base has no commands: not a stall
    assert bag_run.run.metrics["stalled_robots"] == 0, bag_run.run.metrics


def _processes_on_domain(domain: int) -> list[int]:
    """Pids of the processes whose environment sets ROS_DOMAIN_ID to `domain`, this one excepted."""
    marker = f"ROS_DOMAIN_ID={domain}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if marker in (entry / "environ").read_bytes().split(b"\0"):
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def _command_lines(pids: list[int]) -> list[str]:
    """What each of `pids` runs (for a failing assertion's message)."""
    lines = []
    for pid in pids:
        try:
            lines.append(Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:200])
        except OSError:
            lines.append(f"{pid}: gone")
    return lines


def test_a_launcher_killed_outright_leaves_no_agent_or_simulator_behind(tmp_path, ros_domain):
    """SIGKILL (or a timeout that signals only gpg-swarm) gives the launcher no chance to stop its children:
    they go with it, rather than live on in the run's DDS domain and meet the next run there."""
    from gpg_core.formations import formation_scenario
    from gpg_core.scenario import save_scenario

    scenario = save_scenario(formation_scenario("ring", 4, "F1"), tmp_path / "ring4.json")
    launcher = subprocess.Popen([sys.executable, "-m", "gpg_ros.swarm", "--policy", SI, "--scenario", str(scenario),
                                 "--bag", str(tmp_path / "bag"), "--lockstep", "--max-time", "600", "--quiet",
                                 "--no-plots"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and len(_processes_on_domain(ros_domain)) < 3:  # launcher, agents, simulator
            time.sleep(0.2)
        found = _processes_on_domain(ros_domain)
        assert len(found) >= 3, (_command_lines(found), launcher.poll())  # (seen once: 2 after 60 s, which unknown)
    finally:
        launcher.kill()
        launcher.wait()
    end = time.monotonic() + 10
    while time.monotonic() < end and _processes_on_domain(ros_domain):
        time.sleep(0.2)
    assert _processes_on_domain(ros_domain) == []
