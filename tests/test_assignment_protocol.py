"""The assignment protocol (gpg_core.assignment): the merge rule, the flood, the plan, faults, and one robot as
a slice of the batched form. Property tests draw scenes with hypothesis."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gpg_core.assignment.batched import Assignment
from gpg_core.assignment.groups import decentralised_bound, group_labels
from gpg_core.assignment.plan import plan_quiet_rows
from gpg_core.assignment.protocol import (LATE_MOVED_M, MOVED_M, Entries, Messages, ProtocolSpec, entry_hash,
                                          goal_list_id, message_values, protocol_round)
from gpg_core.assignment.robot import RobotAssignment, inbox_of, message_of
from gpg_core.capt import capt_assignment, capt_plan
from gpg_core.policy_folder import ControllerConfig

CONFIG = ControllerConfig()
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def points(count: int, side: float, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """`count` points in a square of `side` (m, grown until they fit loosely), >= `spacing` apart (dart
    throwing)."""
    side = max(side, 1.5 * spacing * np.sqrt(count))
    kept = []
    while len(kept) < count:
        point = rng.uniform(-side / 2, side / 2, 2)
        if all(np.linalg.norm(point - other) >= spacing for other in kept):
            kept.append(point)
    return np.array(kept)


def scene(robots: int, goals: int, side: float, seed: int):
    rng = np.random.default_rng(seed)
    return points(robots, side, 0.5, rng), points(goals, side, 1.0, rng)


def settle(assignment: Assignment, starts: np.ndarray, goals: np.ndarray, steps: int = 40, delivery=None,
           active=None) -> np.ndarray:
    """Control steps of a standing swarm: returns the goals held after them."""
    for _ in range(steps):
        assignment.held(starts[None], goals[None])
        assignment.rounds(starts[None], goals[None], delivery, active)
    return assignment.held(starts[None], goals[None])[0]


def test_an_entry_with_the_later_stamp_wins_and_a_robot_marked_gone_makes_its_entry_anew():
    spec = CONFIG.assignment
    inbox = Messages.none(1, 2, spec)
    state = Assignment(CONFIG, 1, 2).state
    state.begin_epoch(np.array([7]))
    positions = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    protocol_round(spec, state, inbox, np.zeros((1, 2, 2), dtype=bool), positions, 0.0, 3.0)
    before = state.digest.copy()
    inbox.sent[0, 1], inbox.epoch[0, 1], inbox.listed[0, 1, 0] = True, 7, 0
    inbox.slot_id[0, 1, 0] = 0
    inbox.slots[0, 1, 0] = Entries(np.array(0.0), np.array(True), np.zeros(2), np.array(0), np.array(-1))
    delivered = np.zeros((1, 2, 2), dtype=bool)
    delivered[0, 0, 1] = True  # robot 1 says robot 0's entry of stamp 0 is gone
    protocol_round(spec, state, inbox, delivered, positions, 0.02, 3.0)
    assert not state.table.gone[0, 0, 0] and state.table.stamp[0, 0, 0] > 0.0
    assert state.digest[0, 0] != before[0, 0]
    newer = Entries(np.array([1.0]), np.array([False]), np.zeros((1, 2)), np.array([0]), np.array([-1]))
    older = Entries(np.array([0.5]), np.array([True]), np.ones((1, 2)), np.array([9]), np.array([3]))
    assert newer.beats(older).all() and not older.beats(newer).any()


def test_a_digest_names_a_table_whatever_the_order_it_was_learnt_in():
    rng = np.random.default_rng(0)
    ids, stamps, gone, xy = np.arange(20), rng.uniform(0, 5, 20), rng.random(20) < 0.3, rng.normal(size=(20, 2))
    order = rng.permutation(20)
    forward = np.bitwise_xor.reduce(entry_hash(ids, stamps, gone, xy))
    shuffled = np.bitwise_xor.reduce(entry_hash(ids[order], stamps[order], gone[order], xy[order]))
    assert forward == shuffled
    assert goal_list_id(xy) == goal_list_id(xy.copy()) != goal_list_id(xy[order])


def test_a_message_is_bounded_whatever_the_swarm():
    spec = ProtocolSpec()
    sizes = set()
    for robots in (3, 40, 300):
        starts, goals = scene(robots, robots, np.sqrt(robots) * 1.6, 1)
        assignment = Assignment(CONFIG, 1, robots)
        assignment.held(starts[None], goals[None])
        assignment.rounds(starts[None], goals[None])
        filled = (assignment.outbox.slot_id >= 0).sum(-1)
        assert filled.max() <= spec.slots
        sizes.add(assignment.outbox.slot_id.shape[-1] * 7 + assignment.outbox.listed.shape[-1])
    assert len(sizes) == 1 and sizes.pop() < message_values(spec)


@SETTINGS
@given(robots=st.integers(2, 18), extra_goals=st.integers(-3, 3), side=st.floats(2.0, 12.0), seed=st.integers(0, 10_000))
def test_at_quiescence_every_group_holds_capt_of_its_own_robots_over_their_goals(robots, extra_goals, side, seed):
    goal_count = max(1, robots + extra_goals)
    starts, goals = scene(robots, goal_count, side, seed)
    held = settle(Assignment(CONFIG, 1, robots), starts, goals)
    groups = group_labels(starts, CONFIG.assignment.links, CONFIG.comm_radius)
    for label in np.unique(groups):
        members = np.flatnonzero(groups == label)
        theirs = np.array([g for g in range(goal_count) if g >= robots or g in members], dtype=np.int64)  # robot n
        # starts with goal n
        plan = capt_assignment(starts[members], goals[theirs]) if len(theirs) else np.full(len(members), -1)
        np.testing.assert_array_equal(held[members], [theirs[a] if a >= 0 else -1 for a in plan])
    taken = held[held >= 0]
    if len(np.unique(groups)) == 1 or goal_count <= robots:  # no goal held twice; every goal held while robots suffice
        assert len(np.unique(taken)) == len(taken)
    if len(np.unique(groups)) == 1:
        assert len(taken) == min(robots, goal_count)


def first_plan_round(assignment: Assignment, starts: np.ndarray, goals: np.ndarray, steps: int = 20) -> np.ndarray:
    """[N] the round after which each robot of a standing swarm first held a plan (-1: never in `steps` steps)."""
    first = np.full(len(starts), -1)
    for _ in range(steps):
        assignment.held(starts[None], goals[None])
        assignment.rounds(starts[None], goals[None])
        first = np.where((first < 0) & assignment.state.planned[0], assignment.round_index, first)
    return first


def test_a_first_plan_from_a_table_that_lacks_a_robot_waits_the_longer_quiet():
    """Two groups 20 m apart: their tables never hold each other, so each robot's first plan waits
    first_plan_quiet_rounds quiet rounds; one group alone (tables complete) plans after quiet_rounds."""
    rng = np.random.default_rng(3)
    group = points(6, 2.0, 0.5, rng)
    apart = np.concatenate([group, group + [20.0, 0.0]])
    goals = apart + [0.0, 1.5]
    spec = CONFIG.assignment
    assert spec.first_plan_quiet_rounds > spec.quiet_rounds
    complete = first_plan_round(Assignment(CONFIG, 1, 6), group, goals[:6])
    partial = first_plan_round(Assignment(CONFIG, 1, 12), apart, goals)
    assert (complete > 0).all() and (partial > 0).all()
    # the same flood in each group: the wait is the difference of the quiet rounds required
    assert partial.min() - complete.max() >= spec.first_plan_quiet_rounds - spec.quiet_rounds - spec.keepalive_every


def test_groups_that_meet_head_for_provisional_goals_until_they_plan_together():
    """Two groups of 6 plan apart, 20 m from each other; then the second stands 2.5 m from the first. A robot
    that takes up the merged generation leaves the goal of its group's plan for its provisional goal until it
    plans in the generation (ProtocolState.heading_provisional); at quiescence every robot has planned in one
    generation, and the 12 hold CAPT's assignment of them from where they stood over the 12 goals."""
    rng = np.random.default_rng(5)
    group = points(6, 2.0, 0.5, rng)
    goals = np.concatenate([group + [0.0, 1.5], group + [20.0, 1.5]])
    assignment = Assignment(CONFIG, 1, 12)
    settle(assignment, np.concatenate([group, group + [20.0, 0.0]]), goals)
    state = assignment.state
    assert state.planned.all() and len(set(state.generation[0].tolist())) == 1
    met = np.concatenate([group, group + [group[:, 0].max() - group[:, 0].min() + 2.5, 0.0]])
    renewing_seen = 0
    for _ in range(60):
        assignment.held(met[None], goals[None])
        renewing = state.planned[0] & (state.plan_generation[0] != state.generation[0])
        renewing_seen += int(renewing.sum())
        assignment.rounds(met[None], goals[None])
    held = assignment.held(met[None], goals[None])[0]
    assert renewing_seen > 0  # robots did hold a plan of the generation before for a while
    assert len(set(state.generation[0].tolist())) == 1 and (state.plan_generation[0] == state.generation[0]).all()
    entries = state.table.xy[0, 0]  # every table is one now: robot 0's positions of everyone's entries
    assert sorted(held.tolist()) == list(range(12))
    assert held.tolist() == capt_assignment(np.round(entries, 9), goals).tolist()


@pytest.mark.parametrize("moved", [0.5 * (MOVED_M + LATE_MOVED_M), LATE_MOVED_M + 0.5])
def test_a_robot_that_learns_late_of_one_of_its_generation_plans_again_within_it_until_it_has_moved_far(moved):
    """Robots 0 and 1 plan the goals of their own ids while robot 2 is off; they drive `moved` m, and robot 2
    comes on beside robot 1, its entry of their generation. Moved less than LATE_MOVED_M from their entries,
    they plan again within the generation, robot 2 at its entry and they at theirs; moved farther, robot 1
    starts a new generation and the three plan from where they stand. Either way each goal ends with one
    holder, CAPT's of the table's entries."""
    starts = np.array([[0.0, 0.0], [1.0, 0.0], [30.0, 0.0]])
    goals = np.array([[0.0, 4.0], [1.0, 4.0], [2.5, 4.0]])
    assignment = Assignment(CONFIG, 1, 3)
    off = np.array([[True, True, False]])
    settle(assignment, starts, goals, active=off)
    state = assignment.state
    assert state.planned[0, :2].all() and (state.generation[0, :2] == 0).all()
    assert sorted(state.plan_goal[0, :2].tolist()) == [0, 1]  # goal 2 stays robot 2's while it is unknown
    now = np.array([[0.0, moved], [1.0, moved], [2.0, moved + 0.5]])
    held = settle(assignment, now, goals)
    assert state.planned[0].all() and len(set(state.generation[0].tolist())) == 1
    assert (state.generation[0] == 0).all() == (moved < LATE_MOVED_M)
    entries = state.table.xy[0, 0]
    expected = np.concatenate([starts[:2], now[2:]]) if moved < LATE_MOVED_M else now
    assert np.allclose(entries, expected)
    assert held.tolist() == capt_assignment(np.round(entries, 9), goals).tolist()


@SETTINGS
@given(robots=st.integers(4, 16), seed=st.integers(0, 10_000))
def test_the_flood_converges_with_30_percent_of_the_messages_lost(robots, seed):
    starts, goals = scene(robots, robots, 3.0, seed)  # one group: all within a 3 m square
    rng = np.random.default_rng(seed)

    def lossy(follows):
        return follows & (rng.random(follows.shape) >= 0.3)

    held = settle(Assignment(CONFIG, 1, robots), starts, goals, steps=60, delivery=lossy)
    np.testing.assert_array_equal(held, capt_assignment(starts, goals))


@SETTINGS
@given(robots=st.integers(4, 14), spares=st.integers(1, 3), seed=st.integers(0, 10_000))
def test_a_dead_robots_goal_is_taken_by_a_live_one(robots, spares, seed):
    goal_count = robots - spares
    starts, goals = scene(robots, goal_count, 3.0, seed)
    assignment = Assignment(CONFIG, 1, robots)
    held = settle(assignment, starts, goals)
    dead = int(np.flatnonzero(held >= 0)[0])
    active = np.ones((1, robots), dtype=bool)
    active[0, dead] = False
    held = settle(assignment, starts, goals, steps=30, active=active)
    live = np.flatnonzero(active[0])
    assert set(held[live][held[live] >= 0]) == set(range(goal_count))  # every goal held by a live robot, once
    assert len(held[live][held[live] >= 0]) == goal_count


def test_a_link_whose_messages_cannot_reach_a_robot_yet_is_never_marked_gone_by_it():
    """Robot 1 hears robot 0 for a while, then its messages stop reaching robot 1 (a new subscription DDS has not
    matched): counted as silence robot 0 is marked gone after silent_after_s; declared unhearable it is not."""
    starts, goals = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 1.0]])
    spec = CONFIG.assignment
    marked = {}
    for unhearable in (False, True):
        robots = [RobotAssignment(CONFIG, n, 2) for n in range(2)]
        for robot in robots:
            robot.new_goals(goals)
        sent = {}
        for number in range(int(3 * spec.silent_after_s / spec.round_time_s)):
            now = number * spec.round_time_s
            cut = number >= 10
            heard = {0: {1: sent[1]} if 1 in sent and sent[1] is not None else {},
                     1: {0: sent[0]} if 0 in sent and sent[0] is not None and not cut else {}}
            sent = {n: robot.round(now, starts, heard[n], unhearable=(0,) if cut and unhearable and n == 1 else ())
                    for n, robot in enumerate(robots)}
        marked[unhearable] = bool(robots[1].state.table.gone[0, 0, 0])
    assert marked == {False: True, True: False}


def test_one_robot_fed_its_messages_computes_its_row_of_the_batched_rounds():
    starts, goals = scene(12, 10, 4.0, 3)
    batched = Assignment(CONFIG, 1, 12)
    robots = [RobotAssignment(CONFIG, n, 12) for n in range(12)]
    for robot in robots:
        robot.new_goals(goals)
    outbox = {}
    rng = np.random.default_rng(1)
    positions = starts.copy()
    for step in range(12):
        positions = positions + rng.normal(scale=0.02, size=positions.shape)  # the robots move a little
        held = batched.held(positions[None], goals[None])[0]
        assert [robot.goal(positions) for robot in robots] == held.tolist()
        targets = batched._targets
        links = batched.links(positions[None])
        follows_rounds = []
        for round_ in range(batched.rounds_per_step):
            follows_rounds.append(batched.follows(positions[None], links))
            now = batched.round_index * CONFIG.assignment.round_time_s
            sent = {}
            for n, robot in enumerate(robots):
                heard = {j: m for j, m in outbox.items() if follows_rounds[-1][0, n, j]}
                sent[n] = robot.round(now, positions, heard)
            batched.outbox = protocol_round(CONFIG.assignment, batched.state, batched.outbox, follows_rounds[-1],
                                            positions[None], now, CONFIG.comm_radius, None, targets, goals[None],
                                            CONFIG.dynamics.v_max, links)
            plan_quiet_rows(CONFIG.assignment, batched.state, goals[None], batched.cache)
            batched.round_index += 1
            for n, robot in enumerate(robots):
                assert message_of(batched.outbox, 0, n) == sent[n]
                for name in ("digest", "quiet", "round", "generation", "plan_goal"):
                    assert getattr(robot.state, name)[0, 0] == getattr(batched.state, name)[0, n], name
            outbox = {n: m for n, m in sent.items() if m is not None}


def test_a_message_survives_the_round_trip_through_the_inbox():
    starts, goals = scene(6, 6, 2.0, 5)
    assignment = Assignment(CONFIG, 1, 6)
    assignment.held(starts[None], goals[None])
    assignment.rounds(starts[None], goals[None])
    sent = {n: message_of(assignment.outbox, 0, n) for n in range(6)}
    inbox, delivered = inbox_of({n: m for n, m in sent.items() if m is not None}, 6, CONFIG.assignment)
    for n, message in sent.items():
        if message is not None:
            assert message_of(inbox, 0, n) == message and delivered[0, 0, n]


def test_spares_and_free_goals_are_capts():
    for robots, goal_count in ((10, 7), (7, 10)):
        starts, goals = scene(robots, goal_count, 3.0, 11)
        held = settle(Assignment(CONFIG, 1, robots), starts, goals)
        np.testing.assert_array_equal(held, capt_assignment(starts, goals))
        assert (held < 0).sum() == max(0, robots - goal_count)


def test_a_new_goal_list_is_a_new_epoch():
    starts, goals = scene(8, 8, 3.0, 2)
    assignment = Assignment(CONFIG, 1, 8)
    settle(assignment, starts, goals)
    other = goals[::-1] + 0.5
    assignment.restart()
    assert not assignment.held(starts[None], other[None]).size == 0
    assert not assignment.state.planned.any()
    held = settle(assignment, starts, other)
    np.testing.assert_array_equal(held, capt_assignment(starts, other))


def test_rounds_cost_time_a_round_time_that_does_not_divide_the_step_is_refused():
    assert ProtocolSpec(round_time_s=0.02).rounds_per_step(0.1) == 5
    with pytest.raises(ValueError, match="does not divide"):
        ProtocolSpec(round_time_s=0.03).rounds_per_step(0.1)
    with pytest.raises(ValueError, match="unknown key 'slot'"):
        ProtocolSpec.from_dict({"slot": 3})


def test_the_decentralised_bound_of_one_group_is_capts_makespan():
    starts, goals = scene(10, 10, 3.0, 4)
    makespan = capt_plan(starts, goals, 1.0, 0.1).makespan
    bound = decentralised_bound(starts, goals, 8, 3.0, 1.0, 0.1, dt=0.01)
    assert makespan - 0.1 - 0.01 <= bound <= makespan + 0.01  # arriving within the goal radius (0.1 m) counts
