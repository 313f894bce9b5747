"""The decentralised goal swaps: hand-solved pairs, one holder per goal, falling cost, lost messages (the
robots built here are in a run under way, settle_at=None: the settle steps of a goal list's first step are
tests/test_settle.py's)."""
import numpy as np
import pytest

from gpg_core.assignment.swaps import (apply_swaps, initial_goals, keeps_contested_goal, proposals, replacement_goal,
                                       swap_candidates)
from gpg_core.evaluation import evaluate
from gpg_core.graph import graph_shift
from gpg_core.policy_folder import load_policy
from gpg_core.robot_controller import RobotController
from gpg_core.scenario import Scenario


def squared_cost(positions, goals, held):
    return float(((positions - goals[held]) ** 2).sum())


def test_two_robots_holding_each_others_goals_swap():
    positions = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    goals = np.array([[[0.0, 5.0], [1.0, 5.0]]])
    crossed = np.array([[1, 0]])  # robot 0 holds the goal above robot 1 and vice versa
    neighbours, valid = np.array([[[1], [0]]]), np.ones((1, 2, 1), dtype=bool)
    proposal = proposals(positions, goals, crossed, neighbours, valid)
    np.testing.assert_array_equal(proposal, [[1, 0]])  # gain 2 (x0 - x1).(g0 - g1) = 2 m^2 each
    np.testing.assert_array_equal(apply_swaps(crossed, proposal), [[0, 1]])
    # Already straight: no gain, no proposal.
    np.testing.assert_array_equal(proposals(positions, goals, np.array([[0, 1]]), neighbours, valid), [[-1, -1]])


def test_every_change_of_a_robots_goal_is_logged_with_its_cause(caplog):
    """The per-robot assignment logs each goal change at DEBUG (robot_agent's assignment_log writes it to a
    file): the two crossed robots' swap, with the partner named."""
    import logging

    caplog.set_level(logging.DEBUG, logger="gpg_core.assignment.robot")
    policy = load_policy("policies/single_integrator")
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    pair_step(robots, np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[1.0, 5.0], [0.0, 5.0]]))
    assert [r.goal for r in robots] == [1, 0]
    lines = [r.getMessage() for r in caplog.records if r.name == "gpg_core.assignment.robot"]
    assert any("robot 0: goal 0 -> 1: swapped with robot 1 " in line for line in lines)
    assert any("robot 1: goal 1 -> 0: swapped with robot 0 " in line for line in lines)


def test_a_robot_whose_best_partner_is_taken_trades_with_the_next():
    """Robots 2 and 3 gain most trading with each other (16 m^2); robot 0 gains most with 2 (12 m^2) but 2 is
    taken, so in the greedy matching of its view it trades with robot 1 (2 m^2). Proposing its best alone
    (the neighbour lists unknown) it would have waited for robot 2 and lost the step."""
    positions = np.array([[[0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [1.0, 3.0]]])
    goals = np.array([[[3.0, 6.0], [2.0, 5.0], [0.0, 7.0], [2.0, 4.0]]])
    held = np.arange(4)[None]
    everyone = np.array([[[j for j in range(4) if j != n] for n in range(4)]])
    valid = np.ones((1, 4, 3), dtype=bool)
    best_alone = proposals(positions, goals, held, everyone, valid)
    np.testing.assert_array_equal(best_alone, [[2, 2, 3, 2]])
    np.testing.assert_array_equal(apply_swaps(held, best_alone), [[0, 1, 3, 2]])
    greedy = proposals(positions, goals, held, everyone, valid, everyone, valid)
    np.testing.assert_array_equal(greedy, [[1, 0, 3, 2]])
    np.testing.assert_array_equal(apply_swaps(held, greedy), [[1, 0, 3, 2]])


def test_greedy_views_keep_every_mutual_best_swap_and_add_more():
    """On random scenes with the swap graph, every pair that proposes each other by its best gain alone also
    swaps in the greedy matching of the views, and the views swap more pairs in all."""
    rng = np.random.default_rng(7)
    best_alone_swaps = greedy_swaps = 0
    for _ in range(10):
        n = int(rng.integers(20, 60))
        positions = rng.uniform(0, 8, size=(1, n, 2))
        goals = rng.uniform(0, 8, size=(1, n, 2))
        held = rng.permutation(n)[None]
        shift = graph_shift(positions, 10, 3.0)
        listed, listed_valid = shift.index, shift.weight > 0
        candidates = swap_candidates(positions, listed, listed_valid)
        alone = apply_swaps(held, proposals(positions, goals, held, *candidates))
        greedy = apply_swaps(held, proposals(positions, goals, held, *candidates, listed, listed_valid))
        assert sorted(greedy[0]) == list(range(n))
        moved_alone = alone != held
        np.testing.assert_array_equal(greedy[moved_alone], alone[moved_alone])
        assert squared_cost(positions[0], goals[0], greedy[0]) < squared_cost(positions[0], goals[0], held[0])
        best_alone_swaps += int(moved_alone.sum()) // 2
        greedy_swaps += int((greedy != held).sum()) // 2
    assert greedy_swaps > best_alone_swaps


def test_only_mutual_proposals_swap():
    held = np.array([[0, 1, 2]])
    proposal = np.array([[1, 2, 1]])  # 0 -> 1, but 1 and 2 proposed each other
    np.testing.assert_array_equal(apply_swaps(held, proposal), [[0, 2, 1]])


def test_swaps_keep_one_holder_per_goal_and_never_raise_the_cost():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(5, 60))
        positions = rng.uniform(0, 6, size=(1, n, 2))
        goals = rng.uniform(10, 16, size=(1, n, 2))
        held = rng.permutation(n)[None]
        cost = squared_cost(positions[0], goals[0], held[0])
        for _ in range(30):
            shift = graph_shift(positions, 3, 3.0)
            held = apply_swaps(held, proposals(positions, goals, held, shift.index, shift.weight > 0))
            assert sorted(held[0]) == list(range(n))
            new_cost = squared_cost(positions[0], goals[0], held[0])
            assert new_cost <= cost + 1e-9
            cost = new_cost


def test_a_spare_nearer_to_a_goal_takes_it_over_and_two_spares_never_trade():
    """More robots than goals: robots n >= M start with none; a holder and a spare trade when the spare
    is nearer to the goal (its cost counts 0), the pair that gains most."""
    np.testing.assert_array_equal(initial_goals(np.arange(4), goal_count=2), [0, 1, -1, -1])
    positions = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [4.0, 0.0]]])
    goals = np.array([[[5.0, 0.0], [-5.0, 0.0]]])
    held = np.array([[0, 1, -1, -1]])
    everyone = np.array([[[j for j in range(4) if j != n] for n in range(4)]])
    proposal = proposals(positions, goals, held, everyone, np.ones((1, 4, 3), dtype=bool))
    # robot 0 gains most handing goal 0 to the spare at 4 m (24 m^2; trading with robot 1: 20; spare 2: 16)
    np.testing.assert_array_equal(proposal, [[3, 0, 0, 0]])
    np.testing.assert_array_equal(apply_swaps(held, proposal), [[-1, 1, -1, 0]])  # robot 0 now a spare
    spares = proposals(positions[:, 2:], goals, np.array([[-1, -1]]), np.array([[[1], [0]]]),
                       np.ones((1, 2, 1), dtype=bool))
    np.testing.assert_array_equal(spares, [[-1, -1]])


def pair_step(robots, positions, goals, delivered_to=({0, 1}, {0, 1}), step=None) -> list[int]:
    """One control step (number `step`, default the next) of two robots' controllers; delivered_to[r]: the
    robots that hear the other in round r. Returns the swap proposals each sent in the last round."""
    for robot in robots:
        robot.begin_step(positions, np.zeros(2), goals, step=step)
    for round_ in range(2):
        sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
        for robot in robots:
            j = 1 - robot.robot_id
            heard = robot.robot_id in delivered_to[round_]
            robot.absorb({j: sent[j][0]} if heard else {}, {j: sent[j][1]} if heard else {})
    proposals_sent = [r.outgoing_swap()[1] for r in robots]
    for robot in robots:
        robot.finish_step()
    return proposals_sent


def test_a_swap_made_one_sided_by_a_lost_proposal_is_completed_next_step():
    """Robot 1 hears robot 0's proposal but robot 0 misses robot 1's: robot 1 swaps alone, so both
    hold goal 0 and goal 1 has no holder. Next step robot 0 hears robot 1 hold its old goal and
    completes the swap (takes goal 1); robot 1, hearing robot 0 still announce goal 0, waits and
    proposes nothing meanwhile."""
    policy = load_policy("policies/single_integrator")
    assert policy.config.observation.goal_selection == "assigned"
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])  # robot n starts with goal n: crossed
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    for robot in robots:
        assert robot.begin_step(positions, np.zeros(2), goals) == [1 - robot.robot_id]
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
    for robot in robots:
        j = 1 - robot.robot_id
        robot.absorb({j: sent[j][0]}, {j: sent[j][1]})
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
    assert [s[1][:2] for s in sent] == [(0, 1), (1, 0)]  # both propose
    robots[0].absorb({1: sent[1][0]}, {})  # robot 0 misses robot 1's proposal
    robots[1].absorb({0: sent[0][0]}, {0: sent[0][1]})
    for robot in robots:
        robot.finish_step()
    assert [r.goal for r in robots] == [0, 0]  # robot 1 swapped alone
    for robot in robots:
        robot.begin_step(positions, np.zeros(2), goals)
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
    for robot in robots:
        j = 1 - robot.robot_id
        robot.absorb({j: sent[j][0]}, {j: sent[j][1]})
    assert [r.goal for r in robots] == [1, 0]
    assert [r.outgoing_swap()[1] for r in robots] == [-1, -1]  # neither starts another swap this step


def test_a_swap_whose_answers_were_both_lost_is_completed_from_the_proposals_replayed_next_step():
    """Both robots propose each other and both second-round messages are lost: neither swapped, and
    neither knows what the other did. Each step's first round replays the sender's proposal of the step
    before, so next step both learn the swap was mutual and complete it in its first round (before
    the replay each waited UNDO_STEPS steps for an answer that never came, then dropped the swap)."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    assert pair_step(robots, positions, goals, [{0, 1}, set()]) == [1, 0]  # both propose, both answers lost
    assert [r.goal for r in robots] == [0, 1]
    for robot in robots:
        robot.begin_step(positions, np.zeros(2), goals)
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
    assert [fields.proposal for _, fields in sent] == [1, 0]  # the proposals of the step before
    for robot in robots:
        j = 1 - robot.robot_id
        robot.absorb({j: sent[j][0]}, {j: sent[j][1]})
    assert [r.goal for r in robots] == [1, 0]  # completed on both sides in this first round
    assert [r.assignment.open_partner for r in robots] == [1, 0]  # each waits to hear the other leave its goal
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]  # the second round, then the next step
    for robot in robots:
        j = 1 - robot.robot_id
        robot.absorb({j: sent[j][0]}, {j: sent[j][1]})
    for robot in robots:
        robot.finish_step()
    pair_step(robots, positions, goals, [{0, 1}, {0, 1}])
    assert [r.goal for r in robots] == [1, 0] and [r.assignment.open_partner for r in robots] == [-1, -1]


def test_a_robot_that_completes_a_swap_from_a_replayed_proposal_keeps_the_goal_until_its_partner_completes():
    """As above, but next step only robot 1 hears the replay: it takes goal 0 and, its partner still holding
    goal 0, proposes nothing until robot 0, hearing it hold goal 0, completes too (trading goal 0 on at
    once left robot 0 waiting on a partner that no longer held its goal, and goal 1 without a holder)."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    pair_step(robots, positions, goals, [{0, 1}, set()])  # both propose, both answers lost
    assert pair_step(robots, positions, goals, [{1}, set()])[1] == -1  # robot 1 completes and waits
    assert [r.goal for r in robots] == [0, 0] and robots[1].assignment.open_partner == 0
    assert pair_step(robots, positions, goals, [{0}, {0}])[1] == -1  # robot 1 hears nothing: still waits
    assert [r.goal for r in robots] == [1, 0]  # robot 0 heard robot 1 hold its old goal: completed
    pair_step(robots, positions, goals, [{0, 1}, {0, 1}])
    assert [r.goal for r in robots] == [1, 0] and [r.assignment.open_partner for r in robots] == [-1, -1]


def test_an_open_swap_whose_partner_is_not_heard_blocks_new_proposals_and_is_completed_later():
    """Robot 1 swapped alone; then robot 0 hears nothing for two steps (both wait, proposing
    nothing), then both hear each other and robot 0 completes the swap."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]

    def step(delivered_to):
        return pair_step(robots, positions, goals, delivered_to)

    step([{0, 1}, {1}])  # robot 0 misses robot 1's proposal
    assert [r.goal for r in robots] == [0, 0]
    for _ in range(2):
        assert step([{1}, {1}]) == [-1, -1]  # robot 0 hears nothing: both wait, no new proposals
        assert [r.goal for r in robots] == [0, 0]
    step([{0, 1}, {0, 1}])
    assert [r.goal for r in robots] == [1, 0]


def test_an_open_swap_runs_out_after_undo_steps_unheard_and_the_goal_held_twice_is_settled_later():
    """Robot 1 swapped alone and robot 0 then hears nothing from it for UNDO_STEPS steps: its record runs
    out and it proposes again, goal 0 held twice. Once the two hear each other, the contest is settled
    after SETTLE_AFTER_STEPS steps: robot 0, the farther from goal 0, takes goal 1, which robot 1 held
    before."""
    from gpg_core.assignment.robot import SETTLE_AFTER_STEPS, UNDO_STEPS

    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    pair_step(robots, positions, goals, [{0, 1}, {1}])  # robot 0 misses robot 1's proposal
    for _ in range(UNDO_STEPS):
        assert robots[0].assignment.open_partner == 1
        pair_step(robots, positions, goals, [{1}, {1}])  # robot 0 hears nothing
    assert robots[0].assignment.open_partner == -1 and [r.goal for r in robots] == [0, 0]
    for _ in range(SETTLE_AFTER_STEPS + 1):
        pair_step(robots, positions, goals)
    assert [r.goal for r in robots] == [1, 0]


@pytest.mark.parametrize("farther", [0, 1])
def test_a_one_sided_swap_run_out_with_spares_about_leaves_no_goal_without_a_holder(farther):
    """As above, with a spare robot far off (more robots than goals): robot 1 swapped alone and robot 0's
    record ran out unheard (a partner stalled for UNDO_STEPS steps: 33 robots / 30 goals over ROS, one
    agent's step took 1.4 s), so both hold goal 0 and goal 1 has none. The one farther from goal 0 yields it
    and takes goal 1, the other goal of that swap, rather than standing by as a spare: a yielding robot that
    became a spare left goal 1 uncovered for the rest of the run."""
    from gpg_core.assignment.robot import SETTLE_AFTER_STEPS, UNDO_STEPS

    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0], [50.0, 50.0]])  # robot 2: a spare no one hears
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    pair_step(robots, positions, goals, [{0, 1}, {1}])  # robot 0 misses robot 1's proposal
    for _ in range(UNDO_STEPS):
        pair_step(robots, positions, goals, [{1}, {1}])  # robot 0 hears nothing
    assert robots[0].assignment.open_partner == -1 and [r.goal for r in robots] == [0, 0]
    near = positions.copy()
    near[1 - farther] = goals[0] - [0.0, 0.5]  # the other one is now the nearer to goal 0
    for _ in range(2 * UNDO_STEPS + SETTLE_AFTER_STEPS + 1):
        pair_step(robots, near, goals)
    assert sorted(r.goal for r in robots) == [0, 1]
    assert robots[1 - farther].goal == 0


def test_a_late_message_closes_an_open_swap_although_its_round_is_over():
    """Robot 1 swapped alone; next step robot 0 misses robot 1's messages by the deadline, but one
    arrives during the step after (delayed links): its goal alone completes the swap, where waiting
    for an on-time message kept both robots locked for as long as the delays lasted."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    pair_step(robots, positions, goals, [{0, 1}, {1}])  # step 0: robot 0 misses robot 1's proposal
    assert [r.goal for r in robots] == [0, 0]
    pair_step(robots, positions, goals, [{1}, {1}])  # step 1: robot 0 hears nothing in time
    late_goal = robots[1].goal  # what robot 1 announced in step 1, arriving during step 2, with its proposal
    robots[0].hear(1, step=1, round_=(0, 1), goal=late_goal, proposal=0)  # of step 0 replayed (robot 0)
    pair_step(robots, positions, goals, [{1}, {1}])  # step 2: still nothing on time
    assert [r.goal for r in robots] == [1, 0]
    robots[0].hear(1, step=0, round_=(0, 1), goal=1, proposal=-1)  # an even older message changes nothing
    pair_step(robots, positions, goals, [{1}, {1}])
    assert [r.goal for r in robots] == [1, 0]


@pytest.mark.parametrize("answer", [0, -1])
def test_a_late_answer_decides_an_open_swap_as_it_would_have_on_time(answer):
    """Both robots propose; robot 0 misses robot 1's answer by the deadline, so robot 1 swaps alone
    (answer 0: it proposed robot 0) and robot 0 waits. The answer arriving during the next step
    decides robot 0's side the way it would have on time: take goal 1 when robot 1 had proposed it
    (then wait to hear robot 1 leave it, as a robot that swapped does), else nothing (and robot 0 is free
    to propose again at once)."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    for robot in robots:
        robot.begin_step(positions, np.zeros(2), goals, step=0)
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
    for robot in robots:
        robot.absorb({1 - robot.robot_id: sent[1 - robot.robot_id][0]}, {1 - robot.robot_id: sent[1 - robot.robot_id][1]})
    second_round = robots[1].current_round
    sent = [(r.outgoing(), r.outgoing_swap()) for r in robots]
    robots[0].absorb({}, {})  # robot 0 hears nothing by the deadline
    robots[1].absorb({0: sent[0][0]}, {0: sent[0][1]} if answer == 0 else {0: (0, -1, [1])})
    for robot in robots:
        robot.finish_step()
    assert robots[0].goal == 0
    robots[0].hear(1, step=0, round_=second_round, goal=1, proposal=answer)  # late, during step 1
    robots[0].begin_step(positions, np.zeros(2), goals, step=1)
    robots[0].absorb({}, {})  # step 1's messages late as well
    assert robots[0].goal == (1 if answer == 0 else 0)
    # having taken goal 1, it waits until it hears robot 1 hold another; with no swap, it waits for nothing
    assert robots[0].assignment.open_partner == (1 if answer == 0 else -1)


def test_exactly_one_holder_keeps_a_contested_goal_and_the_other_takes_a_free_one():
    goal = np.array([0.0, 0.0])
    xy = {0: np.array([1.0, 0.0]), 1: np.array([0.5, 0.0]), 2: np.array([0.0, 0.5])}  # 1 and 2 tie
    keepers = [n for n in xy if keeps_contested_goal(n, xy[n], [j for j in xy if j != n],
                                                     np.array([xy[j] for j in xy if j != n]), goal)]
    assert keepers == [1]  # the tie goes to the lower id
    goals = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    # Goal 1 is held by a neighbour and a sensed robot stands on goal 3: the nearest free one is 2.
    assert replacement_goal(np.array([1.0, 1.0]), goals, {0, 1}, np.array([[1.05, 3.0]]), 0.2) == 2
    assert replacement_goal(np.array([1.0, 1.0]), goals, {0, 1, 2, 3}, np.zeros((0, 2)), 0.2) == -1


def test_a_goal_held_twice_is_settled_after_a_few_steps_onto_a_goal_no_robot_was_heard_holding():
    """Robots 0 and 1 both hold goal 0 after a step of lost messages. Robot 1, the farther, yields only
    after SETTLE_AFTER_STEPS steps of it (a swap left one-sided by a lost message completes sooner), and then
    passes over goal 2, the nearest, because robot 2 was heard holding it a while ago although it is no
    neighbour now. On links that have lost nothing (no swap can be one-sided) it yields in the first step."""
    from gpg_core.assignment.robot import SETTLE_AFTER_STEPS

    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.2, 0.0], [1.0, 0.0], [100.0, 0.0]])
    goals = np.array([[0.0, 0.0], [5.0, 0.0], [1.5, 0.0]])
    for lost_first in (True, False):
        robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
        robots[1].hear(2, step=0, round_=(0, 1), goal=2, proposal=-1)  # robot 2, long out of range
        pair_step(robots, positions, goals, step=1)
        pair_step(robots, positions, goals, step=2, delivered_to=(set(), set()) if lost_first else ({0, 1}, {0, 1}))
        robots[1].assignment.held[0, 0] = 0
        held = []
        for step in range(3, SETTLE_AFTER_STEPS + 5):
            pair_step(robots, positions, goals, step=step)
            held.append(robots[1].goal)
        wait = SETTLE_AFTER_STEPS if lost_first else 0
        assert held[:wait] == [0] * wait and held[wait] == 1
        assert held[-1] == 1 and robots[0].goal == 0


def test_a_robot_heard_on_another_goal_since_its_first_round_is_no_rival_for_the_goal_it_left():
    """Robots 0 and 1 both hold goal 0 and robot 1 is nearer to it, but robot 1's second-round message, on goal 1
    (it completed a swap), reaches robot 0 before robot 0 is done with the first round (real time). Robot 0
    keeps goal 0: yielding to a robot that has left the goal would leave it with no holder."""
    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = np.array([[1.2, 0.0], [5.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    robots[1].assignment.held[0, 0] = 0
    for robot in robots:
        robot.begin_step(positions, np.zeros(2), goals, step=1)
    layer, hop = robots[1].current_round
    sent = robots[1].outgoing(), robots[1].outgoing_swap()
    assert sent[1][0] == 0
    robots[0].hear(1, 1, (layer, hop + 1), goal=1, proposal=-1)  # robot 1's next round, early
    robots[0].absorb({1: sent[0]}, {1: sent[1]})
    assert robots[0].goal == 0


def test_a_goal_held_twice_is_settled_with_the_robot_standing_on_it_though_it_is_no_swap_candidate():
    """Robots 0 and 1 both hold goal 0, robot 1 standing on it, but with one swap neighbour each (robots
    2 and 3, nearer) neither is the other's swap candidate. Robot 0 listens to the robot on its goal, so
    the two still settle it: robot 1 keeps it, robot 0 takes goal 1, which no robot holds."""
    import dataclasses

    from gpg_core.assignment.robot import SETTLE_AFTER_STEPS

    shipped = load_policy("policies/single_integrator")
    policy = dataclasses.replace(shipped, config=dataclasses.replace(shipped.config, swap_k=1))
    positions = np.array([[0.0, 0.0], [1.4, 0.0], [-0.5, 0.0], [1.9, 0.0]])
    goals = np.array([[1.4, 0.0], [0.0, 2.5], [-0.5, 0.0], [1.9, 0.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(4)]
    robots[1].assignment.held[0, 0] = 0
    for step in range(SETTLE_AFTER_STEPS + 2):
        for robot in robots:
            robot.begin_step(positions, np.zeros(2), goals, step=step)
        assert robots[0].assignment.swap_neighbours == [2] and 1 not in robots[0].assignment.possible_listeners
        while robots[0].exchanging:
            sent = {r.robot_id: (r.outgoing(), r.outgoing_swap()) for r in robots}
            for robot in robots:
                heard = [j for j in robot.listening if j != robot.robot_id]
                robot.absorb({j: sent[j][0] for j in heard}, {j: sent[j][1] for j in heard})
        for robot in robots:
            robot.finish_step()
    assert [r.goal for r in robots] == [1, 0, 2, 3]


def test_a_robot_yielding_a_goal_held_twice_takes_the_goal_its_rival_left_for_it():
    """Robot 1 was heard holding goal 2 and now holds goal 0 too (a swap left one-sided): goal 2 is the
    one the duplicate left free. Robot 0, the farther from goal 0, yields and takes goal 2, not goal 1,
    the nearest goal it heard no one hold (robot 2, out of earshot, holds that one)."""
    from gpg_core.assignment.robot import SETTLE_AFTER_STEPS

    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0], [50.0, 50.0]])
    goals = np.array([[1.0, 0.0], [0.0, 0.6], [0.0, 2.5]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(2)]
    robots[0].hear(1, step=0, round_=(0, 1), goal=2, proposal=-1)
    robots[1].assignment.held[0, 0] = 0
    for step in range(1, SETTLE_AFTER_STEPS + 3):
        pair_step(robots, positions, goals, step=step)
    assert [r.goal for r in robots] == [2, 0]


def test_swap_candidates_are_the_neighbours_and_the_robots_that_list_them():
    """C(n) = N(n) + {j : n in N(j)}, nearest first, the same batched and per robot; the robots a robot
    computes from its sensing as possibly listing it include every one that does."""
    from gpg_core.dense_scenes import dense_scenario
    from gpg_core.assignment.swaps import possible_listeners, robot_candidates, swap_candidates
    from gpg_core.graph import graph_shift

    positions = dense_scenario("gaussian", 150, seed=2).starts
    shift = graph_shift(positions[None], 3, 3.0)
    candidates, valid = swap_candidates(positions[None], shift.index, shift.weight > 0)
    lists = [[int(j) for j, w in zip(shift.index[0, n], shift.weight[0, n]) if w > 0] for n in range(150)]
    for n in range(150):
        listeners = [j for j in range(150) if n in lists[j]]
        expected = robot_candidates(n, positions, lists[n], listeners)
        assert sorted(expected) == sorted(set(lists[n]) | set(listeners))
        assert [int(j) for j, ok in zip(candidates[0, n], valid[0, n]) if ok] == expected
        assert set(listeners) <= set(possible_listeners(n, positions, 3, 3.0, 3.0))
    assert (valid.sum(-1) > 3).any()  # some robot is listed by robots beyond its own 3 neighbours


def test_more_robots_than_goals_cover_every_goal_and_the_spares_stand_by():
    """33 robots for the 30 goals of a formation: every goal covered near CAPT's time (CAPT of the best 30
    robots), no collision (the spares hand goals on and stand by, swaps.standby_points)."""
    import dataclasses

    from gpg_core.evaluation import evaluate
    from gpg_core.formations import formation_scenario

    block = formation_scenario("chevron", 33, "F2").with_goals_shuffled(3)
    scenario = dataclasses.replace(block, goals=block.goals[:30], name="chevron-33-robots-30-goals")
    scenario.validate()
    policy = load_policy("policies/single_integrator")
    metrics = evaluate(policy, scenario, max_time=40.0).metrics
    assert metrics["final_coverage"] == 1.0 and metrics["collisions"] == 0
    assert metrics["time_ratio"] < 1.3


def test_a_spare_standing_on_a_goal_steps_aside_for_its_holder():
    """Robot 2, a spare, starts 0.11 m from goal 0, whose holder (robot 0) is 0.45 m off: too little gain to hand
    it over, so the spare must make room (SPARE_CLEARANCE); standing still, it kept the holder 0.09-0.11 m from
    the goal, on and off it, for good."""
    policy = load_policy("policies/single_integrator")
    scenario = Scenario(name="spare-on-goal", starts=np.array([[0.45, 0.0], [3.3, 0.0], [-0.11, 0.0]]),
                        goals=np.array([[0.0, 0.0], [3.0, 0.0]]))
    run = evaluate(policy, scenario, max_time=10.0, hold_time=2.0)
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["time_to_cover_all_s"] is not None
    assert run.metrics["collisions"] == 0
    assert np.linalg.norm(run.positions[-1, 2]) >= 0.35  # the spare stands clear of the goal
