"""The laboratory's pieces that need no DDS: fault flags, the fault report, delays, deadlines, goal changes."""
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gpg_core.evaluation import RunMonitor, evaluate, summary_table
from gpg_core.formations import formation_scenario
from gpg_core.policy_folder import load_policy
from gpg_core.scenario import ScenarioError, load_scenario, save_scenario, scenario_from_mapping
from gpg_ros.delay_line import DelayLine, SeededDrop
from gpg_ros.fault_plan import FaultPlanError, fault_plan, host_of_robot
from gpg_ros.fault_report import fault_lines, silences

ROOT = Path(__file__).resolve().parents[1]
SI = str(ROOT / "policies" / "single_integrator")


def test_fault_plan_schedules_every_event_in_time_order():
    plan = fault_plan(30, hosts=3, kill=["3:4", "17:5.5"], join=["22:2"], partition=["2:5:10"], estop=["3:6"],
                      delay="0.03:0.02", loss=0.1, bandwidth=2.0)
    assert [(e.t, e.kind, e.target) for e in plan.events()] == [
        (2.0, "join", 22), (3.0, "estop", -1), (4.0, "kill", 3), (5.0, "cut", 2), (5.5, "kill", 17),
        (6.0, "release", -1), (10.0, "heal", 2)]
    assert plan.own_process == {3, 17, 22}
    assert (plan.delay, plan.jitter, plan.loss, plan.bandwidth_mbit) == (0.03, 0.02, 0.1, 2.0)
    assert [host_of_robot(r, 30, 3) for r in (0, 9, 10, 29)] == [1, 1, 2, 3]


@pytest.mark.parametrize("kwargs, message", [
    ({"kill": ["30:1"]}, "not a robot id"),
    ({"kill": ["3"]}, "two fields"),
    ({"loss": 0.1}, "--loss needs --hosts"),
    ({"partition": ["1:5:10"]}, "--partition needs --hosts"),
    ({"partition": ["4:5:10"], "hosts": 3}, "agent hosts 1..3"),
    ({"estop": ["6:3"]}, "later than T0"),
    ({"delay": "0.01:0.02"}, "must not exceed"),
    ({"kill": ["2:1"], "join": ["2:3"]}, "before it joins"),
    ({"estop": ["1:2"], "lockstep": True}, "drop --lockstep"),
])
def test_fault_plan_mistakes_are_one_sentence_naming_the_flag(kwargs, message):
    with pytest.raises(FaultPlanError, match=message):
        fault_plan(30, **kwargs)


def test_gpg_swarm_reports_a_bad_fault_flag_in_one_line(tmp_path):
    scenario = save_scenario(formation_scenario("ring", 4, "F1"), tmp_path / "ring4.json")
    result = subprocess.run([sys.executable, "-m", "gpg_ros.swarm", "--policy", SI, "--scenario", str(scenario),
                             "--bag", str(tmp_path / "bag"), "--loss", "0.2"], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == "gpg-swarm: error: --loss needs --hosts H: packets are dropped by each host's kernel"
    assert not (tmp_path / "bag").exists()


def test_fault_report_tells_a_dead_and_a_cut_off_agent_from_an_overloaded_machine():
    ok, error = 0, 2
    levels = {0: [(t, ok) for t in range(10)],
              1: [(t, ok if t < 4 else error) for t in range(10)],  # silent from 4 s to the end
              2: [(t, error if 5 <= t < 8 else ok) for t in range(10)]}  # silent 5-8 s, then back
    lines = fault_lines(levels, {0: 2}, steps=100, num_robots=3, known={1: "killed by --kill at 3.5 s"})
    assert lines == ["robot_1: no commands from 4.0 s to the end (stopped by the watchdog): killed by --kill at 3.5 s",
                     "robot_2: no commands from 5.0 to 8.0 s (stopped by the watchdog): cut off or stalled, then back"]
    overloaded = fault_lines({r: [(t, ok) for t in range(10)] for r in range(4)}, {0: 5, 1: 4, 2: 6, 3: 3},
                             steps=100, num_robots=4)
    assert len(overloaded) == 1 and "overloaded" in overloaded[0] and "no agent died" in overloaded[0]
    assert silences([(0.0, 0), (1.0, 2), (2.0, 2), (3.0, 1)]) == [(1.0, 3.0)]


def test_delay_line_holds_each_message_its_delay_and_jitter_reorders_within_bounds():
    line = DelayLine(0.03, 0.02, seed=1)
    got = []
    for k in range(200):
        line.push(k * 0.001, got.append, (k, k * 0.001))
    assert line.release(0.0099) == 0  # nothing is due before the shortest delay (10 ms)
    line.release(1.0)
    assert len(got) == 200 and sorted(got) != got  # all out, not in the order they came
    with pytest.raises(ValueError):
        DelayLine(0.01, 0.02)


def test_seeded_drop_loses_the_same_messages_every_time_at_the_rate_asked():
    first, second = SeededDrop(0.3, seed=4), SeededDrop(0.3, seed=4)
    a = [first() for _ in range(5000)]
    assert a == [second() for _ in range(5000)]
    assert abs(sum(a) / 5000 - 0.3) < 0.02 and first.dropped == sum(a)


def test_goal_changes_are_validated_and_round_trip(tmp_path):
    base = formation_scenario("ring", 6, "F1")
    other = formation_scenario("grid", 6, "F1").goals
    scenario = replace(base, goal_changes=[(10.0, other)])
    loaded = load_scenario(save_scenario(scenario, tmp_path / "changing.yaml"))
    assert loaded.goal_changes[0][0] == 10.0 and np.allclose(loaded.goal_changes[0][1], other)
    assert [loaded.goal_list_index(t) for t in (0.0, 9.99, 10.0, 50.0)] == [0, 0, 1, 1]
    data = scenario.to_dict()
    data["goal_changes"] = [{"t": 0.0, "goals": other.tolist()}]
    with pytest.raises(ScenarioError, match=r"goal_changes\[0\] has t = 0.0"):
        scenario_from_mapping(data)
    data["goal_changes"] = [{"t": 5.0, "goals": []}]
    with pytest.raises(ScenarioError, match=r"goal_changes\[0\]"):
        scenario_from_mapping(data)
    data["goal_changes"] = [{"t": 5.0, "goals": other[:4].tolist()}]  # fewer goals than robots: two spares
    assert len(scenario_from_mapping(data).goal_changes[0][1]) == 4


def test_each_goal_list_is_covered_and_reported_on_its_own():
    base = formation_scenario("ring", 10, "F1")
    scenario = replace(base, name="ring-then-grid", goal_changes=[(15.0, formation_scenario("grid", 10, "F1").goals)])
    run = evaluate(load_policy(SI), scenario, max_time=40.0)
    lists = run.metrics["goal_lists"]
    assert [row["t_s"] for row in lists] == [0.0, 15.0]
    assert all(row["final_coverage"] == 1.0 and row["time_ratio"] is not None for row in lists), lists
    assert run.metrics["collisions"] == 0
    monitor = RunMonitor(scenario, 0.1)
    for positions in run.positions[1:]:
        monitor.record(positions)
    assert monitor.run(1.0, True).metrics["goal_lists"] == run.metrics["goal_lists"]  # the bag's bookkeeping
    table = summary_table([run.metrics]).splitlines()  # what gpg-eval, gpg-swarm and gpg-analyze print
    assert table[3].startswith("| ring-then-grid list 0 (from 0 s) | - | 1.000 |")
    assert table[4].startswith("| ring-then-grid list 1 (from 15 s) | - | 1.000 |")
    assert f"| {lists[1]['time_ratio']:.3f} |" in table[4] and table[5].startswith("| **all (1)**")


def test_without_root_the_laboratory_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    pytest.importorskip("rclpy")
    from gpg_ros import swarm

    monkeypatch.setattr("os.geteuid", lambda: 1000)
    scenario = save_scenario(formation_scenario("ring", 4, "F1"), tmp_path / "ring4.json")
    code = swarm.main(["--policy", SI, "--scenario", str(scenario), "--bag", str(tmp_path / "bag"), "--hosts", "2"])
    assert code == 2
    assert capsys.readouterr().err.strip() == ("gpg-swarm: error: the network laboratory (--hosts) needs root, to "
                                               "create network namespaces")
