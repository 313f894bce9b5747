"""Liveness (gpg_core.metrics.StallWatch, in every run's metrics): robots that stand still away from any goal
while more goals are uncovered than robots are moving."""
import numpy as np

from gpg_core.evaluation import RunMonitor
from gpg_core.metrics import blocked_goals, goals_held_twice
from gpg_core.scenario import Scenario


def monitor_of(trajectory, goals, dt=0.1):
    scenario = Scenario(name="stall", starts=np.array(trajectory[0]), goals=np.array(goals))
    monitor = RunMonitor(scenario, dt)
    for positions in trajectory[1:]:
        monitor.record(np.array(positions))
    return monitor.run(v_max=1.0, shield=True).metrics


def test_a_robot_frozen_away_from_its_uncovered_goal_stalls_and_a_spare_standing_by_does_not():
    goals = [[0.0, 0.0], [5.0, 0.0]]
    on_goal, frozen = [0.0, 0.0], [3.0, 0.0]
    # robot 1 stands 2 m short of goal 1 for 4 s, nobody moves: it stalls (from 2 s on)
    stuck = monitor_of([[on_goal, frozen]] * 41, goals)
    assert stuck["stalled_robots"] == 1 and 1.9 <= stuck["stalled_robot_s"] <= 2.1
    # the same, but robot 1 drives on to its goal at 0.5 m/s: no stall, while a spare (robot 2) stands by
    driving = [[on_goal, [3.0 + min(0.05 * k, 2.0), 0.0], [0.0, 1.5]] for k in range(60)]
    run = monitor_of(driving, goals)
    assert run["stalled_robots"] == 0 and run["final_coverage"] == 1.0
    # once the driving robot freezes 1 m short, one goal is uncovered and no one moves: both stall
    halted = [[on_goal, [3.0 + min(0.05 * k, 1.0), 0.0], [0.0, 1.5]] for k in range(80)]
    assert monitor_of(halted, goals)["stalled_robots"] == 2


def test_a_robot_that_drives_off_and_turns_back_within_the_window_does_not_stall():
    """Robot 1 drives 1 m away from its spot at 1 m/s and back (a goal changed twice on the way): it ends the
    2 s window where it began it, but it never stood still, so it does not stall; frozen there, it does."""
    goals = [[0.0, 0.0], [5.0, 0.0]]
    on_goal = [0.0, 0.0]
    out_and_back = [[on_goal, [3.0 + 1.0 - abs(0.1 * k - 1.0), 0.0]] for k in range(21)]
    assert monitor_of(out_and_back, goals)["stalled_robots"] == 0
    frozen = out_and_back + [[on_goal, [3.0, 0.0]]] * 20
    assert monitor_of(frozen, goals)["stalled_robots"] == 1


def test_robots_still_on_the_old_goals_when_a_new_list_comes_do_not_stall_at_once():
    """A goal change at 3 s: the robots stood still on the old list for 3 s; only what they do after the change
    counts (they move off within the window here: no stall)."""
    old, new = [[0.0, 0.0], [5.0, 0.0]], [[0.0, 3.0], [5.0, 3.0]]
    scenario = Scenario(name="change", starts=np.array(old), goals=np.array(old),
                        goal_changes=[(3.0, new)])
    monitor = RunMonitor(scenario, 0.1)
    for k in range(1, 80):
        lift = 0.0 if k <= 30 else min(3.0, 0.1 * (k - 30))
        monitor.record(np.array(old) + [0.0, lift])
    assert monitor.run(v_max=1.0, shield=True).metrics["stalled_robots"] == 0


def test_a_robot_a_fault_stopped_does_not_stall():
    """Robot 1 stands 2 m short of goal 1 for 4 s, as in the first test, but a fault stopped it: not a stall."""
    goals = [[0.0, 0.0], [5.0, 0.0]]
    scenario = Scenario(name="stopped", starts=np.array([[0.0, 0.0], [3.0, 0.0]]), goals=np.array(goals))
    monitor = RunMonitor(scenario, 0.1)
    for _ in range(40):
        monitor.record(np.array([[0.0, 0.0], [3.0, 0.0]]), stopped=[1])
    assert monitor.run(v_max=1.0, shield=True).metrics["stalled_robots"] == 0


def test_a_goal_is_blocked_when_a_stopped_robot_leaves_no_room_within_its_radius():
    """Robots 0.1 m in radius, goals 0.1 m: a robot stopped 0.1 m from goal 0 leaves only the disk's edge clear
    (gpg-eval's robot_loss scene gaussian s3 at 1.5 s); one 0.25 m from goal 1 leaves room; one stopped on goal 2
    covers it."""
    goals = np.array([[0.0, 0.0], [5.0, 0.0], [9.0, 9.0]])
    stopped = np.array([[0.1, 0.0], [5.25, 0.0], [9.05, 9.0]])
    assert blocked_goals(goals, stopped, robot_radius=0.1, goal_radius=0.1).tolist() == [0]
    assert blocked_goals(goals, np.zeros((0, 2)), robot_radius=0.1, goal_radius=0.1).tolist() == []


def test_goals_held_twice_names_each_goal_with_its_holders_in_id_order():
    held = {4: 2, 0: 7, 1: 2, 3: -1, 2: 7, 5: 9, 6: -1}
    assert goals_held_twice(held) == {2: [1, 4], 7: [0, 2]}
    assert goals_held_twice({0: 0, 1: 1, 2: -1, 3: -1}) == {}
