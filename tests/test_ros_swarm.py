"""gpg-swarm over real DDS: lockstep equals gpg-eval, bags are readable, messages are O(N k)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gpg_core.formations import formation_scenario
from gpg_core.scenario import save_scenario

from conftest import claimed_ros_domain

ROOT = Path(__file__).resolve().parents[1]
SI = str(ROOT / "policies" / "single_integrator")


def run(args, timeout=240, **kwargs):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          **kwargs)


# The tests of the one lockstep run share a worker (make test runs `-n 2 --dist loadgroup`): a module fixture is
# made once per worker process, and two workers would each make the 25 s run.
ONE_LOCKSTEP_RUN = pytest.mark.xdist_group("lockstep_run")


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """One lockstep gpg-swarm run of 11 robots for 10 goals, 100 steps, and the gpg-eval rollout of the same
    scenario (goal list shuffled, so the robots' plan over DDS differs from the start convention, and one robot is a
    spare)."""
    pytest.importorskip("rclpy")
    tmp = tmp_path_factory.mktemp("swarm")
    scenario = save_scenario(formation_scenario("chevron", 11, "F3", goal_count=10).with_goals_shuffled(1),
                             tmp / "chevron11x10.json")
    with claimed_ros_domain() as variables:
        swarm = run(["gpg_ros.swarm", "--policy", SI, "--scenario", str(scenario), "--bag", str(tmp / "run_bag"),
                     "--lockstep", "--max-time", "10", "--quiet"], env={**os.environ, **variables})
    evaluation = run(["gpg_core.cli.eval", "--policy", SI, "--scenario", str(scenario), "--out", str(tmp / "eval"),
                      "--max-time", "10"])
    return tmp, swarm, evaluation


@ONE_LOCKSTEP_RUN
def test_lockstep_run_reproduces_gpg_eval_at_every_step(lockstep_run):
    tmp, swarm, evaluation = lockstep_run
    assert swarm.returncode == 0, swarm.stderr[-2000:]
    assert evaluation.returncode == 0, evaluation.stderr[-2000:]
    from gpg_ros.bag_analysis import read_bag

    recorded = read_bag(tmp / "run_bag").run.positions
    reference = np.load(tmp / "eval" / "F3-chevron-11x10-shuffled" / "trajectory.npz")["positions"]
    assert recorded.shape == reference.shape and recorded.shape[0] >= 91
    assert np.abs(recorded - reference).max() < 1e-4


@ONE_LOCKSTEP_RUN
def test_bag_opens_with_rosbags_and_mcap_and_analysis_matches_the_live_run(lockstep_run):
    tmp, swarm, _ = lockstep_run
    bag = tmp / "run_bag"
    assert (bag / "metadata.yaml").is_file()
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types["/swarm/poses"] == "geometry_msgs/msg/PoseArray"
    assert types["/robot_3/odom"] == "nav_msgs/msg/Odometry"
    assert types["/robot_3/gpg/features"] == "std_msgs/msg/Float64MultiArray"
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        summary = make_reader(handle).get_summary()
    schemas = {schema.name for schema in summary.schemas.values()}
    assert {"geometry_msgs/msg/PoseArray", "nav_msgs/msg/Odometry", "rosgraph_msgs/msg/Clock"} <= schemas
    analysis = run(["gpg_ros.analyze", str(bag)])
    assert analysis.returncode == 0, analysis.stderr
    assert "the same from the bag" in analysis.stdout


@ONE_LOCKSTEP_RUN
def test_each_robot_receives_neighbour_count_times_rounds_feature_messages_per_step(lockstep_run):
    tmp, _, _ = lockstep_run
    by_robot_step = diagnostics_by_robot_step(tmp / "run_bag")
    assert len(by_robot_step) >= 11 * 90
    last_step = min(max(step for r, step in by_robot_step if r == robot) for robot in range(11))  # every
    # robot's diagnostics of the run's very last step may not reach the bag before it closes
    final_goals = [by_robot_step[robot, last_step]["goal"] for robot in range(11)]
    assert sorted(final_goals) == [-1] + list(range(10))  # one holder each, one spare
    assert final_goals != list(range(10)) + [-1]  # not the start convention
    for (robot, step), d in by_robot_step.items():
        assert d["received"] == len(d["neighbours"]) * d["rounds"], d
        assert d["hops_late"] == 0
        if d["from_others"]:  # only right after a change of the robots listened to (the filter's neighbours,
            # and the delayed filter's robots within reach of becoming one): an early message of one it left
            earlier = [by_robot_step.get((robot, step - k)) for k in (1, 2)]
            assert any(e is not None and set(e["listening"]) != set(d["listening"]) for e in earlier), d


def diagnostics_by_robot_step(bag: Path) -> dict:
    """{(robot, step): the agent's gpg/diagnostics record of that step} from a recorded bag."""
    from rosbags.highlevel import AnyReader

    records = {}
    with AnyReader([bag]) as reader:
        diagnostics = [c for c in reader.connections if c.topic.endswith("/gpg/diagnostics")]
        for connection, _, raw in reader.messages(connections=diagnostics):
            d = json.loads(reader.deserialize(raw, connection.msgtype).data)
            records[d["robot"], d["step"]] = d
    return records


def test_the_runtime_and_gpg_eval_never_import_torch():
    probe = ("import sys, gpg_ros.robot_agent, gpg_ros.agent_host, gpg_ros.swarm, gpg_sim_node.sim_node, "
             "gpg_ros.analyze, gpg_core.cli.eval; print('torch' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_a_run_stopped_with_sigint_halfway_leaves_a_readable_bag(tmp_path, ros_domain):
    import signal
    import time

    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    scenario = save_scenario(formation_scenario("grid", 10, "F3"), tmp_path / "grid10.json")
    bag = tmp_path / "stopped_bag"
    swarm = subprocess.Popen([sys.executable, "-m", "gpg_ros.swarm", "--policy", SI, "--scenario", str(scenario),
                              "--bag", str(bag), "--lockstep", "--max-time", "60"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    sim_time = 0.0
    while time.monotonic() < deadline and sim_time < 2.0:  # progress lines: "gpg-swarm: t = 2.3 s of 60, ..."
        line = swarm.stderr.readline()
        if line.startswith("gpg-swarm: t = "):
            sim_time = float(line.split()[3])
    swarm.send_signal(signal.SIGINT)
    _, err = swarm.communicate(timeout=60)
    assert swarm.returncode == 130, err[-2000:]
    assert "closed and readable" in err
    with Reader(bag) as reader:
        poses = [c for c in reader.connections if c.topic == "/swarm/poses"]
        assert poses and poses[0].msgcount > 5
        assert sum(1 for _ in reader.messages(connections=poses)) == poses[0].msgcount
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        assert make_reader(handle).get_summary() is not None


def test_real_time_run_drives_the_robots_to_their_goals(tmp_path, ros_domain):
    """Real time end to end. Not asserted: zero collisions. The margin the agents keep covers
    commands one step stale; on a machine loaded past real time (two suites at once on 2
    cores) they get staler, and a collision was seen once in that case."""
    from gpg_ros.bag_analysis import read_bag

    scenario = save_scenario(formation_scenario("ring", 10, "F1"), tmp_path / "ring10.json")
    swarm = run(["gpg_ros.swarm", "--policy", SI, "--scenario", str(scenario), "--bag", str(tmp_path / "rt_bag"),
                 "--max-time", "30", "--quiet", "--no-plots"])
    assert swarm.returncode == 0, swarm.stderr[-2000:]
    bag_run = read_bag(tmp_path / "rt_bag")
    metrics = bag_run.run.metrics
    assert metrics["final_coverage"] >= 0.6, metrics
    assert metrics["min_separation_m"] > 0.1, metrics  # nobody drove through anybody
    # each agent meters its assignment's CPU (benchmarks/cpu_by_thread.py reads it): it grows, and stays a
    # fraction of the run's wall time
    assert set(bag_run.assignment_cpu) == set(range(10)), sorted(bag_run.assignment_cpu)
    for samples in bag_run.assignment_cpu.values():
        cpu = [seconds for _, seconds in samples]
        assert cpu == sorted(cpu) and 0 < cpu[-1] < samples[-1][0] - samples[0][0], samples[:3]
    # every agent's timers run on simulated time (gpg_ros.alarms): each reported on /diagnostics, with the lag
    # of its process
    statuses = agent_statuses(tmp_path / "rt_bag")
    assert set(statuses) == {f"robot_{i}" for i in range(10)}, sorted(statuses)
    assert all(len(values) >= 5 and "process_lag_s" in values[0] for values in statuses.values())


def agent_statuses(bag: Path) -> dict[str, list[dict]]:
    """{hardware id: the key-values of each of its 'robot_<i>: agent' statuses on /diagnostics} from a bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore, statuses = get_typestore(Stores.ROS2_JAZZY), {}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == "/diagnostics"]
        for connection, _, raw in reader.messages(connections=connections):
            for status in typestore.deserialize_cdr(raw, connection.msgtype).status:
                if status.name.endswith(": agent"):
                    statuses.setdefault(status.hardware_id, []).append({kv.key: kv.value for kv in status.values})
    return statuses


def test_lockstep_run_with_more_goals_than_robots_reproduces_gpg_eval(tmp_path):
    """10 robots for 13 goals over DDS in lockstep, a keyed fleet (every robot message signed and checked with
    the fleet key): the run ends with robots on goals >= 10 and equals gpg-eval at every step, and every recorded
    robot message carries the fleet's authenticator."""
    pytest.importorskip("rclpy")
    from gpg_core.evaluation import evaluate
    from gpg_core.policy_folder import load_policy

    scenario = formation_scenario("grid", 10, "F2", goal_count=13).with_goals_shuffled(3)
    offline = evaluate(load_policy(SI), scenario, max_time=6.0)
    assert (offline.goals_held >= 10).any() and len(set(offline.goals_held.tolist())) == 10
    key = tmp_path / "fleet.key"
    key.write_bytes(os.urandom(32).hex().encode())
    key.chmod(0o600)
    assert_lockstep_equals_gpg_eval(save_scenario(scenario, tmp_path / "grid10x13.json"), 6, tmp_path,
                                    swarm_args=("--fleet-key", str(key)))
    from rosbags.rosbag2 import Reader

    from gpg_msgs_py import cdr, topics
    from gpg_msgs_py.fleet_key import FleetKey

    key_id = FleetKey.load(key).key_id
    with Reader(tmp_path / "bag") as reader:
        wanted = [c for c in reader.connections if c.topic.endswith((topics.FEATURES, topics.ASSIGNMENT))]
        labels = [cdr.float64_multi_array_parts(raw)[0] for _, _, raw in reader.messages(connections=wanted)]
    assert labels and all(f"#{key_id}:" in label for label in labels)


def assert_lockstep_equals_gpg_eval(path: Path, max_time: float, tmp_path: Path, policy: str = SI,
                                    swarm_args: tuple = (), eval_args: tuple = ()) -> None:
    """A lockstep gpg-swarm run of the scenario file over DDS and its gpg-eval rollout agree within 1e-4 m at
    every step."""
    with claimed_ros_domain() as variables:
        swarm = run(["gpg_ros.swarm", "--policy", policy, "--scenario", str(path), "--bag", str(tmp_path / "bag"),
                     "--lockstep", "--max-time", str(max_time), "--quiet", *swarm_args], env={**os.environ, **variables})
    evaluation = run(["gpg_core.cli.eval", "--policy", policy, "--scenario", str(path), "--out", str(tmp_path / "eval"),
                      "--max-time", str(max_time), "--no-plots", *eval_args])
    assert swarm.returncode == 0, swarm.stderr[-2000:]
    assert evaluation.returncode == 0, evaluation.stderr[-2000:]
    from gpg_ros.bag_analysis import read_bag

    recorded = read_bag(tmp_path / "bag").run.positions
    reference = np.load(next((tmp_path / "eval").glob("*/trajectory.npz")))["positions"]
    assert recorded.shape == reference.shape
    assert np.abs(recorded - reference).max() < 1e-4


def test_lockstep_run_on_a_dense_scene_reproduces_gpg_eval_with_the_assignments_rounds(tmp_path):
    """13 robots for 12 goals spread among each other (uniform seed 2), listed in random order: over DDS in
    lockstep every robot runs the assignment's rounds of each step on its own topic, from its links' messages,
    and the run equals gpg-eval at every step, the rounds charged their time; the protocol's plan is CAPT's."""
    pytest.importorskip("rclpy")
    from gpg_core.capt import capt_assignment
    from gpg_core.dense_scenes import dense_scenario
    from gpg_core.evaluation import evaluate
    from gpg_core.policy_folder import load_policy

    policy = load_policy(SI)
    scenario = dense_scenario("uniform", 13, 2, goal_count=12)
    offline = evaluate(policy, scenario, max_time=6.0)
    capt = capt_assignment(scenario.starts, scenario.goals)
    assert offline.goals_held.tolist() == capt.tolist()  # one group, started connected: CAPT's own plan
    assert offline.goals_held.tolist() != list(range(12)) + [-1]  # not the start convention
    assert_lockstep_equals_gpg_eval(save_scenario(scenario, tmp_path / "uniform13x12.json"), 6, tmp_path)


@pytest.mark.parametrize("controller", ["vpg", "straight"])
def test_lockstep_runs_of_the_baselines_without_feature_exchange_reproduce_gpg_eval(tmp_path, controller):
    """The fully connected VPG baseline and the hand-written controller exchange no feature vectors; over DDS in
    lockstep each still runs the assignment protocol on its own topic, and its run of 8 robots spread among 8
    goals listed in random order equals gpg-eval's at every step (the ablation's ROS column)."""
    pytest.importorskip("rclpy")
    from gpg_core.dense_scenes import dense_scenario

    scenario = save_scenario(dense_scenario("uniform", 8, 1), tmp_path / "uniform8.json")
    if controller == "vpg":
        assert_lockstep_equals_gpg_eval(scenario, 5, tmp_path, str(ROOT / "policies" / "single_integrator" /
                                                                   "baselines" / "vpg_fc"))
    else:
        assert_lockstep_equals_gpg_eval(scenario, 5, tmp_path, swarm_args=("--agent-param", "controller=straight"),
                                        eval_args=("--controller", "straight"))


def test_lockstep_run_of_a_delayed_policy_sends_one_message_a_step_and_reproduces_gpg_eval(tmp_path):
    """10 robots for 9 goals, the delayed exchange (one feature message per robot per step, taken at the next,
    the assignment on its own topic): over DDS in lockstep the run equals gpg-eval's at every step, and after the
    first step every robot heard each of its neighbours' one message of the step before, never late."""
    pytest.importorskip("rclpy")
    import shutil

    folder = tmp_path / "delayed"
    shutil.copytree(SI, folder)
    description = json.loads((folder / "policy.json").read_text())
    description["filter"].update(exchange="delayed", exchange_rounds=1)
    (folder / "policy.json").write_text(json.dumps(description))
    scenario = formation_scenario("chevron", 10, "F3", goal_count=9).with_goals_shuffled(2)
    assert_lockstep_equals_gpg_eval(save_scenario(scenario, tmp_path / "chevron10x9.json"), 7, tmp_path, str(folder))
    steps = diagnostics_by_robot_step(tmp_path / "bag")
    assert len(steps) >= 10 * 60
    for (robot, step), d in steps.items():
        assert d["rounds"] == 1 and d["hops_late"] == 0, d
        if step >= 1:
            assert d["heard"] == len(d["neighbours"]), d


ONE_SKIPPING_RUN = pytest.mark.xdist_group("skipping_run")  # as ONE_LOCKSTEP_RUN: one worker makes the run


@pytest.fixture(scope="module")
def skipping_run(tmp_path_factory):
    """One real-time gpg-swarm run of the delayed policy on agents that step only every third period
    (control_rate 3.3 Hz at dt 0.1 s: a loaded host; the robots of one process on the same steps): six robots
    in a row whose goals lie in the reverse order of their ids. Its step diagnostics by (robot, step)."""
    pytest.importorskip("rclpy")
    from gpg_core.scenario import Scenario

    tmp = tmp_path_factory.mktemp("skipping")
    starts = [[float(x), 0.0] for x in range(6)]
    goals = [[5.0 - x, 3.0] for x in range(6)]
    scenario = save_scenario(Scenario("reversed-6", starts=starts, goals=goals), tmp / "reversed6.json")
    with claimed_ros_domain() as variables:
        swarm = run(["gpg_ros.swarm", "--policy", str(ROOT / "policies" / "single_integrator_delayed"), "--scenario",
                     str(scenario), "--bag", str(tmp / "bag"), "--max-time", "8", "--quiet", "--no-plots",
                     "--agent-param", "control_rate=3.3"], env={**os.environ, **variables})
    assert swarm.returncode == 0, swarm.stderr[-2000:]
    steps = diagnostics_by_robot_step(tmp / "bag")
    gaps = np.concatenate([np.diff(sorted(step for r, step in steps if r == robot)) for robot in range(6)])
    assert np.median(gaps) >= 2  # the robots did skip steps
    return steps


@ONE_SKIPPING_RUN
def test_real_time_delayed_steps_take_each_neighbours_newest_message_when_the_step_befores_is_missing(skipping_run):
    """Agents that skip steps rarely have a neighbour's message of the step just before theirs; a delayed step
    in real time then takes that neighbour's newest, up to robot_agent.MAX_FEATURE_AGE_S old, so its filter
    still hears its neighbours instead of running on its own terms alone."""
    later = [d for (robot, step), d in skipping_run.items() if step >= 20 and d["neighbours"]]
    assert len(later) >= 6 * 10
    neighbours = sum(len(d["neighbours"]) for d in later)
    assert sum(d["received"] for d in later) <= 0.7 * neighbours  # the step before's messages were often missing
    assert sum(d["heard"] for d in later) >= 0.8 * neighbours  # and older ones stood in (the old code: 0)


@ONE_SKIPPING_RUN
def test_real_time_delayed_agents_that_skip_steps_still_end_on_capts_goals(skipping_run):
    """The assignment's rounds run on their own clock, so each robot of the row ends on CAPT's goal for it
    (robot n on goal 5 - n), each goal with one holder, although the agents step only every third period."""
    steps = skipping_run
    final = {robot: steps[max(key for key in steps if key[0] == robot)]["goal"] for robot in range(6)}
    assert final == {robot: 5 - robot for robot in range(6)}, final  # CAPT's, every goal one holder
    assert all(steps[max(key for key in steps if key[0] == robot)]["planned"] for robot in range(6))
