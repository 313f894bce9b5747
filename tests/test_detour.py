"""Goal vectors bent around sensed obstacles (gpg_core.detour) and the final approach (gpg_core.docking)."""
import numpy as np

from gpg_core.detour import bend_around_obstacles
from gpg_core.docking import dock
from gpg_core.dynamics import Dynamics, command_from_action, integrate
from gpg_core.observation import ObservationSpec

# Two disks 0.05 m apart straight ahead of a robot at the origin: a pocket no robot of radius 0.1 passes.
POCKET = np.array([[[[2.0, 0.4, 0.375], [2.0, -0.4, 0.375]]]])


def bearing(vector):
    return np.degrees(np.arctan2(vector[..., 1], vector[..., 0]))


def test_a_goal_behind_a_pocket_is_bent_past_the_cluster_edge():
    goal = np.array([[[[6.0, 0.1]]]])
    bent = bend_around_obstacles(goal, POCKET, np.ones((1, 1, 2), bool), clearance=0.15)
    # The pair seen from the origin spans atan((0.4 + 0.525) / 2) ~ 25 deg either side of the axis.
    assert abs(bearing(bent[0, 0, 0])) > 30
    assert bearing(bent[0, 0, 0]) > 0  # the goal lies a little to the left: the left edge is nearer
    assert np.linalg.norm(bent) < np.linalg.norm(goal)  # a waypoint at the tangent, not beyond the goal


def test_goals_in_the_open_or_before_the_obstacle_are_unchanged():
    goals = np.array([[[[0.0, 5.0], [1.0, 0.0], [-3.0, 0.2]]]])  # beside, in front of, behind the robot
    bent = bend_around_obstacles(goals, POCKET, np.ones((1, 1, 2), bool), clearance=0.15)
    assert np.array_equal(bent, goals)
    absent = bend_around_obstacles(np.array([[[[6.0, 0.1]]]]), POCKET, np.zeros((1, 1, 2), bool), clearance=0.15)
    assert np.array_equal(absent, np.array([[[[6.0, 0.1]]]]))


def test_disks_with_a_passable_gap_are_separate_clusters():
    apart = POCKET * [1, 2, 1]  # 0.85 m between the disks now: the robot fits through
    goal = np.array([[[[6.0, 0.0]]]])
    bent = bend_around_obstacles(goal, apart, np.ones((1, 1, 2), bool), clearance=0.15)
    assert np.array_equal(bent, goal)


def test_final_approach_lands_on_the_target():
    spec = ObservationSpec()
    observation = np.zeros((1, 1, spec.size))
    observation[..., 0:3] = [0.08, -0.09, 1.0]  # target 0.12 m away, free
    action = np.array([[[0.3, 0.3]]])  # a policy that would settle beside it
    single = Dynamics()
    position, goal = np.zeros((1, 1, 2)), np.array([[[0.08, -0.09]]])
    for _ in range(5):  # blended with the policy down to 0.075 m, then straight on
        observation[..., 0:2] = goal - position
        command = command_from_action(single, dock(single, spec, 0.15, observation, action))
        position, _ = integrate(single, position, np.zeros_like(position), command)
    assert np.allclose(position, goal)
    assert np.array_equal(dock(single, spec, 0.0, observation, action), action)  # off by default
    observation[..., 0:2] = [0.3, 0.0]  # outside the dock radius: the policy's action stands
    assert np.array_equal(dock(single, spec, 0.15, observation, action), action)


def test_point_mass_final_approach_settles_without_overshoot():
    spec = ObservationSpec(include_velocity=True)
    point_mass = Dynamics(kind="double_integrator")
    position, velocity, goal = np.zeros((1, 1, 2)), np.array([[[0.2, 0.0]]]), np.array([[[0.1, 0.05]]])
    for _ in range(40):
        observation = np.zeros((1, 1, spec.size))
        observation[..., 0:2], observation[..., 2] = goal - position, 1.0
        observation[..., -2:] = velocity / spec.v_max
        action = dock(point_mass, spec, 0.15, observation, np.zeros((1, 1, 2)))
        position, velocity = integrate(point_mass, position, velocity, command_from_action(point_mass, action))
    assert np.linalg.norm(position - goal) < 0.01
