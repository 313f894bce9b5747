"""The auction after the settle (gpg_core.assignment.auction): robot by robot equal to the batched form, a valid
and cheaper assignment where the settle's swaps are stuck, components that stop together, and robots cut off from
the rest that keep their goals."""
import dataclasses

import numpy as np
import pytest

from gpg_core.assignment.auction import AUCTION_ROUNDS, RobotAuction, candidate_lists, settle_auction
from gpg_core.assignment.batched import SwapAssignment
from gpg_core.assignment.settle import settle_steps
from gpg_core.assignment.swaps import swap_candidates
from gpg_core.capt import capt_assignment
from gpg_core.dense_scenes import dense_scenario
from gpg_core.evaluation import evaluate
from gpg_core.formations import formation_scenario
from gpg_core.policy_folder import Policy, load_policy

SI = load_policy("policies/single_integrator")
CONFIG = dataclasses.replace(SI.config, auction_rounds=0)  # the settle alone, to feed the auction by hand


def settled(starts: np.ndarray, goals: np.ndarray):
    """(held, kept, auction neighbours per robot, W) after the shipped settle's swap steps."""
    assignment = SwapAssignment(CONFIG, 1, len(starts))
    assignment.settle(starts[None], goals[None])
    held = assignment.held_against(len(goals))[0].copy()
    graph = CONFIG.swap_graph(starts[None])
    candidates, valid = swap_candidates(starts[None], graph.index, graph.weight > 0)
    quiet = settle_steps(goals, CONFIG.comm_radius, CONFIG.settle_rounds)
    return held, assignment.kept[0].copy(), candidate_lists(candidates[0], valid[0]), quiet


def robot_by_robot(starts, goals, held, kept, neighbours, quiet):
    """Every robot its own RobotAuction, hearing only its neighbours' messages of the round before."""
    robots = [RobotAuction(n, starts[n], goals, held[n], kept[n], CONFIG.comm_radius, len(starts), quiet)
              for n in range(len(starts))]
    stopped_at = {}
    while not all(robot.done for robot in robots):
        sent = [robot.outgoing() for robot in robots]
        for n, robot in enumerate(robots):
            if not robot.done:
                robot.hear([sent[j] for j in neighbours[n]])
                if robot.done:
                    stopped_at[n] = robot.round
    results = [robot.result() for robot in robots]
    return np.array([r[0] for r in results]), np.array([r[1] for r in results]), stopped_at


def summed_squares(starts, goals, held):
    return float(sum(((starts[n] - goals[g]) ** 2).sum() for n, g in enumerate(held) if g >= 0))


@pytest.mark.parametrize("robots, goals, seed", [(13, 12, 2), (12, 15, 2), (20, 20, 6)])
def test_each_robot_from_its_messages_ends_where_the_batched_auction_does(robots, goals, seed):
    scene = dense_scenario("uniform", robots, seed, goal_count=goals)
    held, kept, neighbours, quiet = settled(scene.starts, scene.goals)
    batched_held, batched_kept, rounds = settle_auction(scene.starts, scene.goals, held, kept, neighbours,
                                                        CONFIG.comm_radius, quiet)
    each_held, each_kept, stopped_at = robot_by_robot(scene.starts, scene.goals, held, kept, neighbours, quiet)
    assert rounds < AUCTION_ROUNDS  # it stopped, nothing was cut short
    assert np.array_equal(each_held, batched_held) and np.array_equal(each_kept, batched_kept)
    assert set(stopped_at.values()) == {rounds}  # one component: every robot stops in the same round


def test_the_auction_gives_every_goal_one_holder_and_undoes_what_the_swaps_left():
    """13 robots for 12 goals, uniform seed 2: the settle's swaps stop at 3.3 x CAPT's summed squared distance;
    after the auction every goal has one holder, one robot is a spare, and the sum is within 10 % of CAPT's."""
    scene = dense_scenario("uniform", 13, 2, goal_count=12)
    held, kept, neighbours, quiet = settled(scene.starts, scene.goals)
    best = summed_squares(scene.starts, scene.goals, capt_assignment(scene.starts, scene.goals))
    assert summed_squares(scene.starts, scene.goals, held) > 2.5 * best
    after, _, _ = settle_auction(scene.starts, scene.goals, held, kept, neighbours, CONFIG.comm_radius, quiet)
    assert sorted(after[after >= 0].tolist()) == list(range(12)) and (after < 0).sum() == 1
    assert summed_squares(scene.starts, scene.goals, after) < 1.1 * best


def test_a_robot_cut_off_from_the_rest_keeps_its_goal_and_the_others_never_take_it():
    """Twelve robots among their goals, and one 30 m away that no message reaches, holding a goal beside the
    twelve: the twelve trade only the goals they hold and stop together; the lone one knows only its own goal
    and keeps it, so no goal is held twice though neither side heard the other."""
    scene = dense_scenario("uniform", 12, 4)
    starts = np.concatenate([scene.starts, [[30.0, 30.0]]])
    goals = np.concatenate([scene.goals, [[0.3, 0.2]]])  # the lone robot's goal lies among the twelve
    held = np.arange(13)
    graph = CONFIG.swap_graph(starts[None])
    candidates, valid = swap_candidates(starts[None], graph.index, graph.weight > 0)
    neighbours = candidate_lists(candidates[0], valid[0])
    assert len(neighbours[12]) == 0
    kept = np.full(13, -1)
    after, _, rounds = settle_auction(starts, goals, held, kept, neighbours, CONFIG.comm_radius, quiet_rounds=20)
    assert after[12] == 12 and len(set(after.tolist())) == 13
    each, _, stopped_at = robot_by_robot(starts, goals, held, kept, neighbours, 20)
    assert np.array_equal(each, after) and len({stopped_at[n] for n in range(12)}) == 1


def test_gpg_eval_with_the_auction_covers_a_scene_the_swaps_leave_slow():
    """110 robots for 100 goals, uniform seed 63: from the swaps' settle 1.43 x CAPT; with the auction within
    1.3 x, every goal covered, no collision."""
    policy = Policy(dataclasses.replace(SI.config, auction_rounds=AUCTION_ROUNDS), SI.weights, SI.training)
    metrics = evaluate(policy, dense_scenario("uniform", 110, 63, goal_count=100), max_time=40.0).metrics
    assert metrics["final_coverage"] == 1.0 and metrics["collisions"] == 0
    assert metrics["time_ratio"] < 1.3


def test_goals_no_one_won_stay_in_custody():
    """12 robots for 15 goals, uniform seed 2: after the auction the three free goals are not forgotten: each is
    kept by the robot whose won goal is the nearest won goal to it (the run's swaps hand it on from there)."""
    scene = dense_scenario("uniform", 12, 2, goal_count=15)
    held, kept, neighbours, quiet = settled(scene.starts, scene.goals)
    after, kept_after, rounds = settle_auction(scene.starts, scene.goals, held, kept, neighbours,
                                               CONFIG.comm_radius, quiet)
    assert rounds < AUCTION_ROUNDS
    free = set(range(15)) - set(after.tolist())
    assert len(free) == 3 and set(kept_after[kept_after >= 0].tolist()) == free
    for keeper in np.flatnonzero(kept_after >= 0):
        gaps = np.linalg.norm(scene.goals[after] - scene.goals[kept_after[keeper]], axis=1)
        assert after[gaps.argmin()] == after[keeper]


def test_a_robot_holding_a_goal_beyond_its_reach_limit_still_bids_for_it_and_stops():
    """A lone robot 0.5 m from a free goal, holding one 42 m away (beyond its nearest goal + 12 m): it can bid for
    its own goal, so it stops and keeps it (it knows no other). Before, it sought a goal within its reach for
    all 2,000 rounds."""
    scene = dense_scenario("uniform", 12, 4)
    starts = np.concatenate([scene.starts, [[30.0, 30.0]]])
    goals = np.concatenate([scene.goals, [[0.3, 0.2], [30.5, 30.0]]])  # 12: the lone robot's, 13: free
    held = np.arange(13)
    kept = np.full(13, -1)
    kept[0] = 13
    graph = CONFIG.swap_graph(starts[None])
    candidates, valid = swap_candidates(starts[None], graph.index, graph.weight > 0)
    neighbours = candidate_lists(candidates[0], valid[0])
    after, kept_after, rounds = settle_auction(starts, goals, held, kept, neighbours, CONFIG.comm_radius,
                                               quiet_rounds=20)
    assert rounds < AUCTION_ROUNDS and after[12] == 12 and sorted(after[:12].tolist()) == list(range(12))


def test_gpg_eval_hands_a_lone_robot_the_free_goal_beside_it():
    """100 robots for 120 goals, uniform seed 51: a robot alone at the start, 0.58 m from a goal its neighbours'
    auction knew and left free. Kept in custody after the auction, that goal reaches it in the run's swaps:
    within 1.1 x the rectangular CAPT (1.35 x when free goals were dropped after the auction)."""
    metrics = evaluate(SI, dense_scenario("uniform", 100, 51, goal_count=120), max_time=20.0).metrics
    assert metrics["final_coverage"] == 1.0 and metrics["collisions"] == 0
    assert metrics["time_ratio"] < 1.1


def test_robots_facing_the_goals_from_outside_take_no_part_in_the_auction():
    """A 20-robot ring at F2: no robot starts within the goal list's bounding box, so after the settle no robot
    takes part and gpg-eval's assignment keeps the settle's goals without a round; robot by robot, the settle's
    messages leave every robot knowing the same. One more goal behind the robots stretches the box over them:
    they all take part again and the auction runs."""
    from gpg_core.assignment.auction import taking_part

    scene = formation_scenario("ring", 20, "F2")
    held, kept, neighbours, quiet = settled(scene.starts, scene.goals)
    assert not taking_part(scene.starts, scene.goals, neighbours, quiet).any()
    policy = dataclasses.replace(CONFIG, auction_rounds=AUCTION_ROUNDS)
    assignment = SwapAssignment(policy, 1, 20)
    assignment.settle(scene.starts[None], scene.goals[None])
    assert assignment.auction_rounds[0] == 0 and np.array_equal(assignment.held[0], held)
    goals = np.concatenate([scene.goals, [scene.starts.min(axis=0) - 0.5]])
    held, kept, neighbours, quiet = settled(scene.starts, goals)
    assert taking_part(scene.starts, goals, neighbours, quiet).all()
    assignment = SwapAssignment(policy, 1, 20)
    assignment.settle(scene.starts[None], goals[None])
    assert assignment.auction_rounds[0] > quiet
