"""gpg-analyze on bags that are not one run's: one line, exit 2 (the bags are written with rosbags, as the recorder
writes them)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from gpg_msgs_py import topics  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def write_bag(path: Path, scenarios: list[dict], poses: list[np.ndarray], dt: float = 0.1, start: float = 0.0) -> Path:
    """A rosbag2 MCAP bag with one /swarm/scenario message per mapping of `scenarios` and one /swarm/poses per
    array [N, 2] of `poses`, stamped start + k dt (s)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    String, PoseArray = store.types["std_msgs/msg/String"], store.types["geometry_msgs/msg/PoseArray"]
    Pose, Point = store.types["geometry_msgs/msg/Pose"], store.types["geometry_msgs/msg/Point"]
    Quaternion, Header = store.types["geometry_msgs/msg/Quaternion"], store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        scenario_connection = writer.add_connection(topics.SCENARIO, "std_msgs/msg/String", typestore=store)
        poses_connection = writer.add_connection(topics.SWARM_POSES, "geometry_msgs/msg/PoseArray", typestore=store)
        for k, scenario in enumerate(scenarios):
            writer.write(scenario_connection, k, store.serialize_cdr(String(data=json.dumps(scenario)),
                                                                     "std_msgs/msg/String"))
        for k, points in enumerate(poses):
            sec, nanosec = divmod(int(round(start * 1e9)) + int(round(k * dt * 1e9)), 10**9)
            msg = PoseArray(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id="world"),
                            poses=[Pose(position=Point(x=float(x), y=float(y), z=0.0),
                                        orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)) for x, y in points])
            writer.write(poses_connection, 10**9 + k, store.serialize_cdr(msg, "geometry_msgs/msg/PoseArray"))
    return path


SCENE = {"name": "two", "robot_radius": 0.1, "goal_radius": 0.1, "starts": [[0, 0], [1, 0]], "goals": [[0, 1], [1, 1]],
         "dynamics": {"v_max": 1.0}}  # the simulator's description: the scenario and the run's dynamics


def analyze(bag: Path):
    return subprocess.run([sys.executable, "-m", "gpg_ros.analyze", str(bag), "--out", str(bag.parent / "plots")],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_a_bag_of_one_run_is_analysed(tmp_path):
    starts = np.array(SCENE["starts"], dtype=float)
    bag = write_bag(tmp_path / "one", [SCENE], [starts + [0.0, 0.1 * k] for k in range(11)])
    result = analyze(bag)
    assert result.returncode == 0, result.stderr
    assert "| two | 2 | 1.000 |" in result.stdout


@pytest.mark.parametrize("scenarios, poses, message", [
    ([SCENE], [np.zeros((2, 2)) + [[0, 0], [1, 0]], np.array([[5.0, 5.0], [6.0, 5.0], [7.0, 5.0]])],
     "1 /swarm/poses messages (the first at t = 0.10 s) hold 3 robots where the scenario has 2: poses of another "
     "run on the same ROS domain were recorded with this one"),
    ([SCENE, {**SCENE, "name": "other"}], [np.array([[0.0, 0.0], [1.0, 0.0]])],
     "the bag holds two different /swarm/scenario messages: two runs on one ROS domain were recorded together"),
])
def test_a_bag_where_two_runs_merged_is_one_clear_line(tmp_path, scenarios, poses, message):
    bag = write_bag(tmp_path / "merged", scenarios, poses)
    result = analyze(bag)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == f"gpg-analyze: error: {bag}: {message}"


def test_a_plain_recorded_bag_is_analysed_with_the_scenario_file(tmp_path):
    """`ros2 bag record /swarm/poses` on a real fleet: no /swarm/scenario, poses stamped in ROS time."""
    from gpg_core.scenario import load_scenario, save_scenario, Scenario

    starts = np.array(SCENE["starts"], dtype=float)
    scenario_file = save_scenario(Scenario("two", starts, np.array(SCENE["goals"], dtype=float)),
                                  tmp_path / "two.json")
    bag = write_bag(tmp_path / "plain", [], [starts + [0.0, 0.1 * k] for k in range(11)], start=1_798_000_000.0)
    without = analyze(bag)
    assert without.returncode == 2 and without.stderr.strip() == (
        f"gpg-analyze: error: {bag}: no /swarm/scenario message (not a gpg-swarm bag): give the scenario file with "
        f"--scenario FILE")
    result = subprocess.run([sys.executable, "-m", "gpg_ros.analyze", str(bag), "--scenario", str(scenario_file),
                             "--v-max", "0.5", "--out", str(tmp_path / "plots")], capture_output=True, text=True,
                            cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "| two | 2 | 1.000 |" in result.stdout and "the bag has no final /swarm/status" in result.stdout
    assert load_scenario(scenario_file).num_robots == 2
    wrong = save_scenario(Scenario("three", np.array([[0.0, 0], [1, 0], [2, 0]]), np.array([[0.0, 1], [1, 1], [2, 1]])),
                          tmp_path / "three.json")
    mismatch = subprocess.run([sys.executable, "-m", "gpg_ros.analyze", str(bag), "--scenario", str(wrong)],
                              capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert mismatch.returncode == 2 and mismatch.stderr.strip() == (
        f"gpg-analyze: error: {bag}: every /swarm/poses message holds 2 robots where the scenario three has 3: not "
        f"this run's scenario")
