"""Custody of free goals with more goals than robots (gpg_core.assignment.custody): one holder or keeper per goal,
outcomes both robots of a pair agree on, a summed squared distance that never rises, and a free goal beside a
robot far from its own reaching it."""
import dataclasses

import numpy as np

from gpg_core.assignment.batched import SwapAssignment
from gpg_core.assignment.custody import initial_custody, keeper_step, pair_outcome
from gpg_core.dense_scenes import dense_scenario
from gpg_core.evaluation import evaluate
from gpg_core.policy_folder import load_policy

MIN_GAIN = 0.3


def test_free_goals_start_in_the_custody_of_the_first_robots():
    np.testing.assert_array_equal(initial_custody(4, 6), [4, 5, -1, -1])
    np.testing.assert_array_equal(initial_custody(3, 3), [-1, -1, -1])
    np.testing.assert_array_equal(initial_custody(2, 7), [2, 3])  # one custody each: goals 4.. stay free


def test_both_robots_of_a_pair_get_the_same_outcome_and_the_pool_keeps_every_goal_once():
    rng = np.random.default_rng(0)
    goals = rng.uniform(0, 6, (1, 8, 2))
    for _ in range(200):
        xy = rng.uniform(0, 6, (2, 2))
        held = rng.choice(8, 4, replace=False)
        kept = np.where(rng.random(2) < 0.5, held[2:], -1)
        if (kept < 0).all():
            kept[0] = held[2]
        a, b = rng.choice(10, 2, replace=False)
        seen_from_a = pair_outcome(np.array([a]), np.array([b]), xy[[0]], xy[[1]], goals, held[[0]], held[[1]],
                                   kept[[0]], kept[[1]], MIN_GAIN)
        seen_from_b = pair_outcome(np.array([b]), np.array([a]), xy[[1]], xy[[0]], goals, held[[1]], held[[0]],
                                   kept[[1]], kept[[0]], MIN_GAIN)
        own_goal, their_goal, own_kept, their_kept = (int(v[0]) for v in seen_from_a)
        assert (own_goal, their_goal, own_kept, their_kept) == tuple(int(v[0]) for v in (
            seen_from_b[1], seen_from_b[0], seen_from_b[3], seen_from_b[2]))
        pool = sorted(int(g) for g in [held[0], held[1], *kept] if g >= 0)
        after = sorted(g for g in (own_goal, their_goal, own_kept, their_kept) if g >= 0)
        assert after == pool and own_goal >= 0 and their_goal >= 0
        before_cost = ((xy[0] - goals[0, held[0]]) ** 2).sum() + ((xy[1] - goals[0, held[1]]) ** 2).sum()
        after_cost = ((xy[0] - goals[0, own_goal]) ** 2).sum() + ((xy[1] - goals[0, their_goal]) ** 2).sum()
        assert after_cost <= before_cost + 1e-12


def test_a_robot_keeping_a_goal_nearer_than_its_own_trades_the_two():
    goals = np.array([[5.0, 0.0], [0.5, 0.0]])
    held, kept = keeper_step(np.zeros((1, 2)), goals, np.array([0]), np.array([1]), MIN_GAIN)
    assert (held[0], kept[0]) == (1, 0)
    held, kept = keeper_step(np.zeros((1, 2)), goals, np.array([1]), np.array([0]), MIN_GAIN)
    assert (held[0], kept[0]) == (1, 0)  # its own is the nearer: it keeps both as they are


def test_a_free_goal_beside_a_robot_far_from_its_own_reaches_it():
    """Robot 0 holds goal 0, 6 m off; robot 1 stands on goal 1 and keeps goal 2, free, beside robot 0: their pool
    gives robot 0 goal 2 and leaves goal 0 in custody, so the two goals near the robots are the ones held (the
    settle's swaps alone: the auction would deal the goals itself before any swap)."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    goals = np.array([[[6.0, 0.0], [1.0, 0.0], [0.0, 0.3]]])
    assignment = SwapAssignment(dataclasses.replace(policy.config, auction_rounds=0), 1, 2)
    assignment.held_against(3)
    np.testing.assert_array_equal(assignment.kept, [[2, -1]])
    assignment.settle(positions, goals)
    assert sorted(assignment.held[0]) == [1, 2] and assignment.held[0, 0] == 2
    assert sorted(assignment.kept[0]) == [-1, 0]


def test_settling_with_more_goals_than_robots_holds_distinct_goals_and_never_raises_the_cost():
    """60 robots, 80 goals, uniform: through every settle step each goal is held or kept by at most one robot,
    every robot holds one, and the summed squared distance of the held goals never rises."""
    policy = load_policy("policies/single_integrator")
    scenario = dense_scenario("uniform", 60, 5, goal_count=80)
    positions, goals = scenario.starts[None], scenario.goals[None]
    assignment = SwapAssignment(policy.config, 1, 60)
    assignment.held_against(80)
    cost = lambda: float(((positions[0] - goals[0][assignment.held[0]]) ** 2).sum())
    costs = [cost()]
    graph = policy.config.swap_graph(positions)
    for _ in range(40):
        assignment._swap_step(positions, goals, graph)
        named = [int(g) for g in np.concatenate([assignment.held[0], assignment.kept[0]]) if g >= 0]
        assert len(named) == len(set(named)) == 80
        assert (assignment.held[0] >= 0).all()
        costs.append(cost())
    assert all(later <= earlier + 1e-9 for earlier, later in zip(costs, costs[1:]))
    assert costs[-1] < 0.2 * costs[0]


def test_more_goals_than_robots_are_covered_with_distinct_goals_near_capt():
    """60 robots, 80 goals, uniform: every robot ends on a goal of its own within 1.3 x the rectangular CAPT time
    (free goals never entering the swaps took 1.55 x on 100 / 120)."""
    policy = load_policy("policies/single_integrator")
    run = evaluate(policy, dense_scenario("uniform", 60, 5, goal_count=80), max_time=30.0)
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0
    assert run.metrics["time_ratio"] <= 1.3
    assert len(set(run.goals_held.tolist())) == 60 and (run.goals_held >= 0).all()
