import numpy as np
import pytest

from gpg_core.capt import capt_assignment, capt_plan


def test_crossing_is_resolved_by_the_assignment():
    # Two robots and two goals swapped across a square: the straight crossing costs 2 * 8, the parallel one 2 * 4.
    starts = np.array([[0.0, 0.0], [0.0, 2.0]])
    goals = np.array([[2.0, 2.0], [2.0, 0.0]])
    assert capt_assignment(starts, goals).tolist() == [1, 0]
    plan = capt_plan(starts, goals, v_max=0.5, robot_radius=0.1)
    assert plan.makespan == pytest.approx(2.0 / 0.5)
    assert np.allclose(plan.positions(plan.makespan / 2), [[1.0, 0.0], [1.0, 2.0]])
    assert np.allclose(plan.positions(100.0), goals[[1, 0]])


def test_squared_distances_not_distances():
    # Sum of distances ties (1 + 3 = 2 + 2), sum of squares prefers the balanced pairing (8 < 10).
    starts = np.array([[0.0, 0.0], [4.0, 0.0]])
    goals = np.array([[2.0, 0.0], [3.0, 0.0]])
    # pairing A: 0->2 (2), 4->3 (1): squares 5; pairing B: 0->3 (3), 4->2 (2): squares 13
    assert capt_assignment(starts, goals).tolist() == [0, 1]
    plan = capt_plan(starts, goals, v_max=1.0, robot_radius=0.1)
    assert plan.makespan == pytest.approx(2.0)


def test_makespan_of_three_robots():
    starts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    goals = starts + [0.0, 3.0]
    plan = capt_plan(starts, goals, v_max=1.5, robot_radius=0.1)
    assert plan.assignment.tolist() == [0, 1, 2]
    assert plan.makespan == pytest.approx(2.0)
    assert plan.precondition_holds and plan.precondition_message == ""


def test_precondition_names_the_offending_pair():
    starts = np.array([[0.0, 0.0], [0.25, 0.0], [3.0, 0.0]])  # 0.25 m < 2 sqrt(2) 0.1 = 0.283 m
    goals = np.array([[0.0, 5.0], [1.0, 5.0], [2.0, 5.0]])
    plan = capt_plan(starts, goals, v_max=1.0, robot_radius=0.1)
    assert not plan.precondition_holds
    assert "starts 0 and 1" in plan.precondition_message and "0.283" in plan.precondition_message
    tight_goals = np.array([[0.0, 5.0], [0.0, 5.2], [2.0, 5.0]])
    plan = capt_plan(starts + [[0, 0], [1, 0], [0, 0]], tight_goals, v_max=1.0, robot_radius=0.1)
    assert not plan.precondition_holds and "goals" in plan.precondition_message
