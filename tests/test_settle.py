"""Settling the assignment before the robots move (gpg_core.assignment.settle): W, the settled assignment, the
per-robot form equal to the batched one, who settles and who does not."""
import dataclasses

import numpy as np
import pytest

from gpg_core.assignment.batched import SwapAssignment
from gpg_core.assignment.settle import settle_steps
from gpg_core.assignment.swaps import proposals, swap_candidates
from gpg_core.dense_scenes import dense_scenario
from gpg_core.evaluation import evaluate
from gpg_core.faults import EvalFaults
from gpg_core.policy_folder import Policy, load_policy
from gpg_core.robot_controller import RobotController


def settling_policy(limit: int = 600) -> Policy:
    """The shipped single-integrator weights with `limit` settle steps (whatever the folder says)."""
    policy = load_policy("policies/single_integrator")
    return Policy(dataclasses.replace(policy.config, settle_rounds=limit), policy.weights, policy.training)


def test_settle_steps_are_six_per_communication_radius_of_the_goal_lists_diagonal():
    goals = np.array([[0.0, 0.0], [18.0, 24.0], [5.0, 5.0]])  # diagonal 30 m
    assert settle_steps(goals, comm_radius=3.0, limit=600) == 60
    assert settle_steps(goals, comm_radius=3.0, limit=12) == 12
    assert settle_steps(goals, comm_radius=3.0, limit=0) == 0
    assert settle_steps(goals[:1], comm_radius=3.0, limit=600) == 0  # one goal: nothing to hand on


def test_settled_assignment_is_swap_stable_and_far_cheaper_before_anyone_moves():
    """Uniform scene of 100 robots: the settle steps leave no pair of swap candidates that would trade, each goal
    with one holder, and a summed squared distance far below the start's (robot n holding goal n)."""
    policy = settling_policy()
    scenario = dense_scenario("uniform", 100, 3)
    positions, goals = scenario.starts[None], scenario.goals[None]
    assignment = SwapAssignment(policy.config, 1, 100)
    start = assignment.held.copy()
    assignment.settle(positions, goals)
    held = assignment.held
    assert sorted(held[0]) == list(range(100))
    assert 0 < assignment.settled_after[0] <= settle_steps(scenario.goals, 3.0, 600)
    cost = lambda h: float(((positions[0] - goals[0][h[0]]) ** 2).sum())
    assert cost(held) < 0.1 * cost(start)
    graph = policy.config.swap_graph(positions)
    candidates = swap_candidates(positions, graph.index, graph.weight > 0)
    proposal = proposals(positions, goals, held, *candidates, graph.index, graph.weight > 0,
                         min_gain=policy.config.swap_min_gain)
    assert (proposal < 0).all()
    assignment.settle(positions, goals)  # only the first step of a goal list settles
    np.testing.assert_array_equal(assignment.held, held)

    unsettled = SwapAssignment(dataclasses.replace(policy.config, settle_rounds=0), 1, 100)
    unsettled.settle(positions, goals)
    np.testing.assert_array_equal(unsettled.held, start)


@pytest.mark.parametrize("kind, goal_count", [("clusters", 24), ("two_lines", 24), ("uniform", 20), ("uniform", 30)])
def test_per_robot_settling_over_messages_equals_the_batched_rollout_also_after_a_goal_change(kind, goal_count):
    """Robot by robot, settle rounds passed as messages, the run equals gpg-eval's batched one, at the start and
    when a new goal list comes (its first step settles again), with spares too (24 robots, 20 goals) and with
    free goals kept in custody (24 robots, 30 goals)."""
    policy = settling_policy()
    scenario = dense_scenario(kind, 24, 1, goal_count=goal_count)
    later = dense_scenario("uniform", 24, 2).goals
    scenario = dataclasses.replace(scenario, goal_changes=[(3.0, later)])
    batched = evaluate(policy, scenario, max_time=6.0, hold_time=1e9)
    per_robot = evaluate(policy, scenario, max_time=6.0, hold_time=1e9, per_robot=True)
    assert batched.positions.shape == per_robot.positions.shape == (61, 24, 2)
    assert np.abs(batched.positions - per_robot.positions).max() < 1e-9
    unsettled = evaluate(Policy(dataclasses.replace(policy.config, settle_rounds=0), policy.weights), scenario,
                         max_time=6.0, hold_time=1e9)
    assert np.abs(unsettled.positions[1] - batched.positions[1]).max() > 0.01  # settling changed the first move


def test_a_robot_settles_only_at_the_step_its_goal_list_came_into_force():
    policy = settling_policy()
    scenario = dense_scenario("uniform", 10, 4)
    settle = settle_steps(scenario.goals, policy.config.comm_radius, 600)
    assert settle > 0

    def rounds_of_step(robot, step):
        """(settle rounds, auction rounds, filter rounds) of the robot's step, alone (it hears no one)."""
        robot.begin_step(scenario.starts, np.zeros(2), scenario.goals, step=step)
        layers = []
        while robot.exchanging:
            layers.append(robot.current_round[0])
            robot.absorb({})
        robot.finish_step()
        return (layers.count(robot.settle_layer), layers.count(robot.auction_layer),
                sum(layer < robot.settle_layer for layer in layers))

    filter_rounds = policy.weights.exchange_rounds
    from gpg_core.assignment.auction import starts_among

    among = int(np.flatnonzero(starts_among(scenario.starts, scenario.goals))[0])  # one that takes part in it
    robot = RobotController(policy, among)  # in at the start: settles at step 0, then its auction
    settle_rounds, auction_rounds, rounds = rounds_of_step(robot, 0)
    assert (settle_rounds, rounds) == (2 * settle, filter_rounds) and auction_rounds > 0
    assert rounds_of_step(robot, 1) == (0, 0, filter_rounds)
    robot.reset_assignment(settle_at=5)  # a goal list in force from step 5, heard at step 2
    assert rounds_of_step(robot, 5) == (2 * settle, auction_rounds, filter_rounds)
    joiner = RobotController(policy, 3)  # switched on at step 8 of a run under way: never settles alone
    assert rounds_of_step(joiner, 8) == (0, 0, filter_rounds)
    real_time = RobotController(policy, 1, settle_at=None)
    assert rounds_of_step(real_time, 0) == (0, 0, filter_rounds)


def test_a_robot_joining_after_the_settle_enters_the_assignment_and_every_goal_is_covered():
    """gpg-eval --join with settling: the robots in from the start settle without the one still switched off,
    which takes its goal once it comes (loss.py frees it meanwhile for a spare)."""
    policy = settling_policy()
    scenario = dense_scenario("uniform", 24, 5, goal_count=22)
    run = evaluate(policy, scenario, max_time=40.0, faults=EvalFaults(joins={3: 2.0}))
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0
    held = sorted(g for g in run.goals_held if g >= 0)
    assert held == list(range(22))
