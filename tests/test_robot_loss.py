"""Robots that stop or join late: their goals go to live robots (the assignment protocol's silence rule), in
gpg-eval's per-robot rollout with faults (gpg_core.faults)."""
import dataclasses

import numpy as np
import pytest

from gpg_core.evaluation import evaluate
from gpg_core.faults import EvalFaults, FaultError, PerRobotControl, parse_kill
from gpg_core.formations import formation_scenario
from gpg_core.metrics import goals_held_twice
from gpg_core.policy_folder import Policy, load_policy
from gpg_core.scenario import Scenario


def test_goals_of_stopped_robots_are_taken_by_spares():
    """33 robots for 30 goals, 3 robots that hold goals stopped a third of the way: every goal is still
    covered, by the spares, with no collision."""
    block = formation_scenario("grid", 33, "F1").with_goals_shuffled(4)
    scenario = dataclasses.replace(block, goals=block.goals[:30], name="grid-33x30")
    policy = load_policy("policies/single_integrator")
    reference = evaluate(policy, scenario, max_time=40.0).metrics
    faults = EvalFaults(kills={3: 2.5, 11: 2.5, 20: 2.5})
    run = evaluate(policy, scenario, max_time=60.0, faults=faults)
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0
    assert run.metrics["time_ratio"] < 2.0 * reference["time_ratio"] + 0.5
    assert all(run.goals_held[r] >= 0 for r in faults.kills)  # the stopped robots never gave theirs up,
    covered_by = {g: n for n, g in enumerate(run.goals_held) if g >= 0 and n not in faults.kills}
    assert len(covered_by) == 30  # yet a live robot holds every goal
    # so, the stopped robots counted, their goals are held twice; gpg-eval's metric counts the live robots only
    with_the_stopped = goals_held_twice(dict(enumerate(run.goals_held.tolist())))
    assert sorted(with_the_stopped) == sorted(run.goals_held[r] for r in faults.kills)
    assert all(set(robots) & set(faults.kills) for robots in with_the_stopped.values())
    assert run.metrics["goals_held_twice"] == {}


def test_lost_messages_cost_time_not_coverage():
    scenario = formation_scenario("chevron", 20, "F1").with_goals_shuffled(2)
    run = evaluate(load_policy("policies/single_integrator"), scenario, max_time=40.0, faults=EvalFaults(0.3, seed=1))
    assert run.metrics["messages_lost"] > 0
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0


def test_a_message_sent_twice_is_lost_only_when_both_copies_are():
    """--copies 2 (robot_agent's feature_repeats in real time): at 30 % loss per copy, 9 % of the messages."""
    policy = load_policy("policies/single_integrator")
    rates = {}
    for copies in (1, 2):
        control = PerRobotControl(policy, 0.1, 2, EvalFaults(loss=0.3, seed=4, copies=copies))
        rates[copies] = 1 - np.mean([control._delivered() for _ in range(20000)])
    assert abs(rates[1] - 0.3) < 0.015 and abs(rates[2] - 0.09) < 0.01


def test_fault_arguments_are_checked():
    assert parse_kill("3:4.5") == (3, 4.5)
    for text in ("3", "a:1", "-1:2", "2:-1"):
        with pytest.raises(FaultError):
            parse_kill(text)
    with pytest.raises(FaultError, match="robots 0..9"):
        EvalFaults(kills={12: 1.0}).check(10)
    with pytest.raises(FaultError, match="probability"):
        EvalFaults(loss=1.0).check(10)
    with pytest.raises(FaultError, match="--copies 0"):
        EvalFaults(loss=0.3, copies=0).check(10)
    with pytest.raises(FaultError, match="--join 10"):
        EvalFaults(joins={10: 1.0}).check(10)
    with pytest.raises(FaultError, match="either stop or join"):
        EvalFaults(kills={3: 1.0}, joins={3: 2.0}).check(10)
    with pytest.raises(FaultError, match="--join 'x'"):
        parse_kill("x", "--join")


def test_a_robot_that_joins_late_enters_the_assignment_and_a_spare_covers_for_it_meanwhile():
    """11 robots for 10 goals, robot 2 (holding goal 2 by the start convention) switched on at 3 s: its silent
    neighbours free goal 2 for the spare, which covers it; once robot 2 is heard, one of the two keeps it."""
    block = formation_scenario("grid", 11, "F1").with_goals_shuffled(4)
    scenario = dataclasses.replace(block, goals=block.goals[:10], name="grid-11x10")
    policy = load_policy("policies/single_integrator")
    reference = evaluate(policy, scenario, max_time=40.0).metrics
    run = evaluate(policy, scenario, max_time=40.0, hold_time=6.0, faults=EvalFaults(joins={2: 3.0}))
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0
    assert run.metrics["time_to_cover_all_s"] <= reference["time_to_cover_all_s"] + 1.0
    held = [g for g in run.goals_held if g >= 0]
    assert sorted(held) == list(range(10))  # every goal one holder, the late robot among them or the spare
    alone = dataclasses.replace(block, name="grid-11")  # no spare
    late = evaluate(policy, alone, max_time=40.0, faults=EvalFaults(joins={2: 3.0}))
    assert late.metrics["final_coverage"] == 1.0 and late.metrics["collisions"] == 0
    assert late.metrics["time_to_cover_all_s"] > 3.0  # its own goal waited for it


def test_a_goal_beside_a_stopped_robot_stays_covered_once_reached():
    """Robot 0 stops at the start 0.12 m from its goal (robot radius 0.1: it covers nothing, and no other robot
    gets nearer to it than 0.2 m); the spare takes the goal and reaches 0.08-0.1 m of it on the far side.
    It stays there: a robot on its final approach takes no deadlock-breaking detour (before, the detour
    pushed it out of the 0.1 m goal radius every 0.5 s)."""
    scenario = Scenario(name="stopped-beside-goal", starts=np.array([[0.12, 0.0], [-2.5, 0.4]]),
                        goals=np.array([[0.0, 0.0]]), robot_radius=0.1, goal_radius=0.1)
    run = evaluate(load_policy("policies/single_integrator"), scenario, max_time=20.0, hold_time=6.0,
                   faults=EvalFaults(kills={0: 0.0}))
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0
    reached = int(np.argmax(run.coverage >= 1.0))
    assert reached > 0 and run.coverage[reached:].min() == 1.0  # covered from then on, not on and off
    assert run.metrics["min_separation_m"] >= 0.2 - 1e-6