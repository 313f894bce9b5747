"""Robots that stop: their goals are freed and taken by spares (gpg_core.assignment.loss), in gpg-eval's
per-robot rollout with faults (gpg_core.faults)."""
import dataclasses

import numpy as np
import pytest

from gpg_core.evaluation import evaluate
from gpg_core.faults import EvalFaults, FaultError, PerRobotControl, parse_kill
from gpg_core.formations import formation_scenario
from gpg_core.policy_folder import Policy, load_policy
from gpg_core.scenario import Scenario
from gpg_core.assignment.loss import GONE_AFTER_STEPS, TAKEN_NEWS_STEPS, LossWatch


def test_a_silent_robot_is_presumed_gone_and_its_goal_spreads_as_an_orphan_until_someone_holds_it():
    watch = LossWatch()
    watch.heard(sender=4, step=0, goal=7)
    goals_heard = {4: (7, 0)}.get
    for step in range(GONE_AFTER_STEPS):
        watch.listen(step, [4], goals_heard)
        assert 4 not in watch.gone and not watch.orphans
    watch.listen(GONE_AFTER_STEPS, [4], goals_heard)
    assert watch.gone == {4} and watch.orphans == {7: 0} and watch.told(GONE_AFTER_STEPS) == (((7, 0),), ())
    other = LossWatch()  # a robot that never heard robot 4 learns of the orphan from a message
    other.heard(sender=2, step=11, goal=3, orphans=((7, 0),))
    assert other.orphans == {7: 0}
    far = np.zeros((8, 2))
    far[7] = [20.0, 0.0]  # 20 m away: out of reach at first, within it once nearer spares had their chance
    assert other.adopt(np.zeros(2), far, step=5) == -1 and other.orphans == {7: 0}
    assert other.adopt(np.zeros(2), far, step=170) == 7 and not other.orphans
    both = LossWatch()  # two orphans, and a spare heard nearer to the first: this spare takes the second
    both.heard(sender=2, step=11, goal=3, orphans=((5, 0),))
    both.heard(sender=2, step=11, goal=3, orphans=((6, 0),))
    two = np.zeros((8, 2))
    two[5], two[6] = [1.0, 0.0], [-2.0, 0.0]
    assert both.adopt(np.zeros(2), two, step=11, rivals_xy=np.array([[1.2, 0.0]])) == 6 and both.orphans == {5: 0}
    assert both.adopt(np.zeros(2), two, step=11, rivals_xy=np.array([[1.2, 0.0]])) == -1  # the rival's to take
    watch.heard(sender=9, step=12, goal=7)  # an adopter announces it
    assert not watch.orphans
    watch.heard(sender=4, step=13, goal=7)  # robot 4 back from a partition
    assert 4 not in watch.gone


def test_news_that_an_orphan_was_taken_spreads_and_drops_older_orphans_of_that_goal():
    """A robot that hears orphan 7 held again tells so in its messages; a robot that never heard the
    holder drops the orphan on that news alone (and passes it on), and so does one told of the orphan by a
    robot that had not heard the news; an orphan of the same goal from after the news stays."""
    near = LossWatch()  # heard of the orphan, then hears the adopter hold it
    near.heard(sender=2, step=11, goal=3, orphans=((7, 0),))
    near.heard(sender=9, step=20, goal=7)
    assert not near.orphans and near.told(40, step=20)[1] == ((7, 20, -1, -1, -1),)
    far = LossWatch()  # knows the orphan, never hears the adopter, hears the news
    far.heard(sender=2, step=11, goal=3, orphans=((7, 0),))
    far.heard(sender=5, step=21, goal=4, taken=((7, 20),))
    assert not far.orphans and far.told(42, step=21)[1] == ((7, 20, -1, -1, -1),)
    told_late = LossWatch()  # knows it held: told of the stale orphan, it tells the news instead of keeping it
    told_late.heard(sender=5, step=21, goal=4, taken=((7, 20),))
    told_late.heard(sender=6, step=22, goal=1, orphans=((7, 0),))
    assert not told_late.orphans
    later = LossWatch()  # goal 7's new holder went silent after the news: that orphan stands
    later.heard(sender=6, step=30, goal=1, orphans=((7, 25),))
    later.heard(sender=5, step=31, goal=4, taken=((7, 20),))
    assert later.orphans == {7: 25}
    assert far.told(44, step=21 + TAKEN_NEWS_STEPS + 1)[1] == ()  # told for TAKEN_NEWS_STEPS steps


def test_a_spare_yields_an_orphan_only_to_a_better_claim_on_that_same_orphan():
    """A spare takes orphan 7 (its holder last heard at step 30), 3 m away. A nearer spare's claim on an
    earlier orphan of goal 7 (step 10) is stale and never makes it yield: goal 7 would be left with no
    holder. A nearer spare's claim on the same orphan does."""
    watch = LossWatch()
    watch.heard(sender=2, step=40, goal=3, orphans=((7, 30),))
    watch.heard(sender=5, step=41, goal=4, taken=((7, 12, 10, 50, 9),))  # held at step 12, before the orphan
    goals = np.zeros((8, 2))
    goals[7] = [3.0, 0.0]
    assert watch.adopt(np.zeros(2), goals, step=41, robot=1) == 7 and not watch.outclaimed(7)
    assert watch.told(0, step=41)[1] == ((7, 41, 30, 300, 1),)  # its own claim, told as taken news
    watch.heard(sender=6, step=42, goal=1, taken=((7, 41, 30, 250, 4),))
    assert watch.outclaimed(7)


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


def test_lost_messages_cost_time_not_coverage():
    scenario = formation_scenario("chevron", 20, "F1").with_goals_shuffled(2)
    run = evaluate(load_policy("policies/single_integrator"), scenario, max_time=40.0, faults=EvalFaults(0.3, seed=1))
    assert run.metrics["messages_lost"] > 0
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0


@pytest.mark.parametrize("goal_count, auction", [(30, True), (36, False)])
def test_after_a_burst_of_loss_every_goal_has_one_holder_and_swaps_only_lower_the_cost(goal_count, auction):
    """30 robots on a dense scene of 30 goals (and of 36 with the settle's swaps alone, so that free goals stay in
    custody from the first step: the auction re-deals them first, and its bursts left 36 goals unbroken), 40 %
    of the messages lost for the first 3 s, none after. Once the messages have flowed for 3 s: every robot holds
    a goal of its own (no robot without a goal while one is free, none held twice), and every step's swaps lower
    the summed squared distance at that step's positions (the invariants the settle and completion paths
    restore)."""
    from gpg_core.dense_scenes import dense_scenario

    class BurstOfLoss(PerRobotControl):
        step = 0

        def commands(self, positions, velocities, goals, obstacles, step, dt, shield):
            self.step = step
            return super().commands(positions, velocities, goals, obstacles, step, dt, shield)

        def _delivered(self):
            return self.step >= 30 or super()._delivered()

    scenario = dense_scenario("uniform", 30, seed=3, goal_count=goal_count)
    policy = load_policy("policies/single_integrator")
    if not auction:
        policy = Policy(dataclasses.replace(policy.config, auction_rounds=0), policy.weights, policy.training)
    control = BurstOfLoss(policy, scenario.robot_radius, 30, EvalFaults(loss=0.4, seed=2))
    world_xy, goals = scenario.starts.copy(), scenario.goals
    cost = lambda xy, held: float(((xy - goals[held]) ** 2).sum())  # noqa: E731
    broken = 0  # steps of the burst with a goal held twice or by none
    for step in range(90):
        before = control.goals_held(len(goals))
        command = control.commands(world_xy, np.zeros_like(world_xy), goals, np.zeros((0, 3)), step, 0.1, True)
        after = control.goals_held(len(goals))
        own_goals = (after >= 0).all() and len(set(after.tolist())) == 30
        broken += step < 30 and not own_goals
        if step >= 60:
            assert own_goals, f"step {step}: goals held {sorted(after.tolist())}"
            assert cost(world_xy, after) <= cost(world_xy, before) + 1e-9
        world_xy = world_xy + command * 0.1
    assert control.messages_lost > 0 and broken > 0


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


def test_a_robot_never_heard_frees_its_start_goal_only_if_listened_to_from_the_start():
    """Silent from the start (not yet switched on): its start goal (its own index) is freed. First listened to
    later and never heard: it may have swapped its start goal away before it went, so nothing is freed."""
    from_start = LossWatch()
    start_goal = lambda robot: (robot, -1)  # noqa: E731  (RobotSwapAssignment._goal_left_by of a robot never heard)
    for step in range(GONE_AFTER_STEPS + 1):
        from_start.listen(step, [6], start_goal)
    assert from_start.gone == {6} and from_start.orphans == {6: -1}
    later = LossWatch()
    later.listen(0, [], start_goal)
    for step in range(5, 5 + GONE_AFTER_STEPS + 1):
        later.listen(step, [6], start_goal)
    assert later.gone == {6} and not later.orphans


def test_a_partner_that_dies_right_after_a_swap_has_the_goal_it_took_freed_by_the_robot_it_swapped_with():
    """Robots 0 and 1 start 2.5 m apart holding each other's goals and swap in the first step; robot 0 stops
    at 0.1 s. Only robot 1 knows which goal robot 0 took (the spare, robot 2, never heard robot 0), and
    robot 1 drives out of range of it within 0.5 s: it keeps listening to its partner for
    GONE_AFTER_STEPS + 1 steps after the swap, presumes it gone and frees that goal for the spare."""
    scenario = Scenario(name="swap-then-stop", starts=np.array([[0.0, 0.0], [2.5, 0.0], [6.0, 1.5]]),
                        goals=np.array([[8.0, 0.0], [-3.0, 0.0]]), robot_radius=0.1, goal_radius=0.1)
    run = evaluate(load_policy("policies/single_integrator"), scenario, max_time=30.0,
                   faults=EvalFaults(kills={0: 0.1}))
    assert run.goals_held[0] == 1  # robot 0 took the goal on its side, then stopped short of it
    assert run.metrics["final_coverage"] == 1.0 and run.metrics["collisions"] == 0
    assert sorted(run.goals_held[1:]) == [0, 1]  # robot 1 and the spare hold both goals


def control_step(controllers, number, alive, positions, goals, lost=frozenset()):
    """Control step `number` of the RobotControllers `alive` (indices into `controllers`), each message to
    every robot listening except those in lost: (round, receiver, sender) messages that do not arrive."""
    for n in alive:
        controllers[n].begin_step(positions, np.zeros(2), goals, step=number)
    for round_ in range(2):
        sent = {n: (controllers[n].outgoing(), controllers[n].outgoing_swap()) for n in alive}
        for n in alive:
            heard = [j for j in controllers[n].listening if j in sent and (round_, n, j) not in lost]
            controllers[n].absorb({j: sent[j][0] for j in heard}, {j: sent[j][1] for j in heard})
    for n in alive:
        controllers[n].finish_step()


def test_a_partner_that_dies_before_completing_a_one_sided_swap_leaves_the_goal_it_was_given_to_a_spare():
    """Robots 0 and 1 hold each other's goals and propose a swap; robot 0 misses robot 1's answer, so robot 1
    swaps alone (both hold goal 0). Robot 0 is heard once more, still on goal 0, and stops before it hears
    robot 1 again: it never takes goal 1. Robot 1, the only one that knows the swap, frees goal 1 (the goal it
    gave the partner that never took it), not goal 0, which it holds itself; the spare takes goal 1. Before,
    goal 1 stayed without a holder for good (33 robots / 30 goals over ROS, a robot stopped 0.2 s after such a
    swap: 0.967 covered at 40 s)."""
    from gpg_core.robot_controller import RobotController

    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, -1.0]])  # robot 2: a spare
    goals = np.array([[1.0, 5.0], [0.0, 5.0]])  # crossed: robot n starts with goal n
    robots = [RobotController(policy, n, settle_at=None) for n in range(3)]

    def step(number, alive, lost):
        control_step(robots, number, alive, positions, goals, lost)

    step(0, [0, 1, 2], lost={(1, 0, 1)})  # robot 0 misses robot 1's answer: robot 1 swaps alone
    assert [r.goal for r in robots] == [0, 0, -1]
    step(1, [0, 1, 2], lost={(0, 0, 1), (1, 0, 1)})  # robot 1 hears robot 0 still on goal 0; robot 0 hears nothing
    assert [r.goal for r in robots] == [0, 0, -1]
    for number in range(2, 2 + 3 * GONE_AFTER_STEPS):  # robot 0 has stopped
        step(number, [1, 2], lost=set())
    assert 0 in robots[1].assignment.loss.gone
    assert [robots[1].goal, robots[2].goal] == [0, 1]


def test_a_spare_whose_swap_is_still_open_takes_no_orphan_until_the_swap_is_closed():
    """Robot 1 stops after step 0; just before the others presume it gone, robot 0 hands its goal to the spare,
    robot 2, which misses robot 0's answer: robot 0 is now a spare and robot 2's side of the swap is open when
    goal 1 becomes an orphan. Robot 2 first closes the swap (it takes goal 0, which robot 0 was heard to
    leave), and robot 0 takes the orphan. Before, robot 2 took the orphan and dropped the open swap, so goal 0
    had no holder for good (33 robots / 30 goals over ROS, a robot not yet heard 0.8 s into the run taken for
    gone: 0.967 covered)."""
    import copy

    from gpg_core.robot_controller import RobotController

    policy = load_policy("policies/single_integrator")
    apart = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])  # the spare no nearer to either goal than its holder
    beside = apart.copy()
    beside[2] = [0.0, 3.0]  # the spare 2 m from goal 0, which robot 0 holds 5 m away: robot 0 hands it over
    goals = np.array([[0.0, 5.0], [3.0, 5.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(3)]

    def step(controllers, number, positions, lost=frozenset()):
        """Control step `number` of robots 0 and 2 (robot 1 is heard in step 0 only); lost: (round, receiver,
        sender) messages that do not arrive."""
        control_step(controllers, number, [0, 1, 2] if number == 0 else [0, 2], positions, goals, lost)

    number = 0
    while True:  # up to the step before the one in which robot 1 is presumed gone (a probe runs both ahead)
        probe = copy.deepcopy(robots)
        step(probe, number, apart)
        step(probe, number + 1, apart)
        if probe[2].goal == 1:  # the spare took robot 1's goal in step number + 1
            break
        step(robots, number, apart)
        assert [r.goal for r in robots] == [0, 1, -1]
        number += 1
        assert number < 3 * GONE_AFTER_STEPS
    step(robots, number, beside, lost={(1, 2, 0)})  # robot 2 misses robot 0's answer
    assert (robots[0].goal, robots[2].goal) == (-1, -1) and robots[2].assignment.open_partner == 0
    for later in range(number + 1, number + 4):
        step(robots, later, beside)
    assert 1 in robots[0].assignment.loss.gone and 1 in robots[2].assignment.loss.gone
    assert (robots[0].goal, robots[2].goal) == (1, 0)


def test_two_spares_out_of_earshot_that_take_one_orphan_settle_it_by_the_news_before_they_meet():
    """Robot 0 holds goal 0 and stops after step 0. Spares 2 and 3, 2.5 m and 2.8 m from that goal on either
    side of it and 5.3 m apart (beyond the 3 m radius: neither hears the other), both presume robot 0 gone in
    the same step and take its goal. Robot 1, which hears both, passes on each one's claim; spare 3, the
    farther, yields the goal to spare 2 and stands by again, while they still cannot hear each other. Before,
    both held it until they met at the goal, and an orphan that needed spare 3 waited for it (110 robots /
    100 goals, uniform seed 7, ten stopped: a spare was free again only 0.6 s after such a double take)."""
    from gpg_core.robot_controller import RobotController

    policy = load_policy("policies/single_integrator")
    positions = np.array([[0.0, 0.0], [0.0, 1.0], [-2.5, 0.0], [2.8, 0.0]])
    goals = np.array([[0.0, 0.0], [0.0, 1.0]])
    robots = [RobotController(policy, n, settle_at=None) for n in range(4)]
    control_step(robots, 0, [0, 1, 2, 3], positions, goals)
    both_took = None
    for number in range(1, 3 * GONE_AFTER_STEPS):
        control_step(robots, number, [1, 2, 3], positions, goals)
        assert 3 not in robots[2].listening and 2 not in robots[3].listening  # out of earshot throughout
        if both_took is None and robots[2].goal == robots[3].goal == 0:
            both_took = number
    assert both_took is not None  # the double take this test is about happened
    assert [r.goal for r in robots[1:]] == [1, 0, -1]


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


def test_the_gone_timeout_is_short_on_links_that_lose_nothing_and_long_on_lossy_ones():
    """Five robots heard every step for 40 steps: the estimate of a live robot's per-step silence is 1 / 197,
    and a robot silent for 3 steps is presumed gone; its own silence does not lengthen that timeout. A robot
    heard every other step keeps the longest timeout, GONE_AFTER_STEPS."""
    clean = LossWatch()
    for step in range(43):
        for j in range(1, 6 if step < 40 else 5):  # robot 5 last heard at step 39
            clean.heard(sender=j, step=step, goal=j)
        clean.listen(step, range(1, 6), {5: (5, 39)}.get)
        assert (5 in clean.gone) == (step >= 42)
    assert clean.timeout_steps() == 3 and clean.orphans == {5: 39}
    lossy = LossWatch()
    for step in range(200):
        if step % 2 == 0:
            lossy.heard(sender=1, step=step, goal=1)
        lossy.listen(step, [1], {1: (1, step)}.get)
    assert lossy.timeout_steps() == GONE_AFTER_STEPS and not lossy.gone


def test_a_robot_that_stalled_and_was_heard_again_makes_the_timeout_outlast_that_stall():
    """Five robots heard every step for 300 steps (a timeout of 3 steps), but robot 1 silent for steps
    100-103 and heard again at 104, a stalled agent: from then on a robot is presumed gone only after 5 steps
    of silence, one more than that stall, though the estimate of a per-step silence alone would say 3. Robot 2
    silent from step 300 on is presumed gone at step 304 with it, at step 302 without."""
    watch = LossWatch()
    for step in range(306):
        for j in range(1, 6):
            if not (j == 1 and 100 <= step < 104) and not (j == 2 and step >= 300):
                watch.heard(sender=j, step=step, goal=j)
        watch.listen(step, range(1, 6), {2: (2, 299)}.get)
        if step == 99:
            assert watch.timeout_steps() == 3
        assert (2 in watch.gone) == (step >= 304)
    assert watch.longest_silence == 4 and watch.timeout_steps() == 5 and 1 not in watch.gone
