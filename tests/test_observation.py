import json

import numpy as np
import pytest

from gpg_core import neighbors
from gpg_core.assignment.spares import standby_points
from gpg_core.metrics import coverage
from gpg_core.observation import ObservationSpec, observe, saturate
from gpg_core.policy_folder import CONFIG_FILE, PolicyError, load_policy


def test_saturation_is_linear_near_and_a_direction_far():
    assert np.allclose(saturate(np.array([0.3, -0.4]), 1.0), [0.3, -0.4])
    assert np.allclose(saturate(np.array([30.0, -40.0]), 1.0), [0.6, -0.8])


def test_the_held_goal_comes_first_and_a_spare_sees_its_stand_by_point():
    spec = ObservationSpec(n_goals=2, n_robots=1)
    positions = np.array([[[0.0, 0.0], [5.0, 0.0]]])
    goals = np.array([[[0.5, 0.0], [0.0, 0.8]]])
    x = observe(spec, positions, goals, held=np.array([[1, -1]]))
    assert np.allclose(x[0, 0, :3], [0.0, 0.8, 1.0])  # robot 0 holds goal 1: first, although goal 0 is nearer
    assert np.allclose(x[0, 0, 3:6], [0.5, 0.0, 1.0])  # then the nearest other goal
    standby = standby_points(positions[:, 1:], goals)[0, 0]  # robot 1, a spare, 4.5 m from its nearest goal
    assert np.allclose(x[0, 1, :2], saturate(standby - positions[0, 1], spec.feature_scale))
    plain = observe(ObservationSpec(n_goals=2, n_robots=1, goal_selection="nearest"), positions, goals)
    assert np.allclose(plain[0, 0, :2], [0.5, 0.0])  # the paper's rule: the nearest goal first


def test_a_policy_file_of_the_retired_goal_selection_is_a_clear_error(tmp_path, random_policy_folder):
    description = json.loads((random_policy_folder / CONFIG_FILE).read_text())
    description["observation"].update(claim_robots=16, memory_goals=32, target_bonus=0.5)  # older files list these
    (random_policy_folder / CONFIG_FILE).write_text(json.dumps(description))
    assert load_policy(random_policy_folder).config.observation.goal_selection == "assigned"
    description["observation"]["goal_selection"] = "unclaimed"
    (random_policy_folder / CONFIG_FILE).write_text(json.dumps(description))
    with pytest.raises(PolicyError, match="goal_selection 'unclaimed', expected one of"):
        load_policy(random_policy_folder)


def test_robots_beyond_the_sensing_radius_are_padding():
    spec = ObservationSpec(n_goals=1, n_robots=2, sense_radius=1.0)
    positions = np.array([[[0.0, 0.0], [0.5, 0.0], [5.0, 0.0]]])
    x = observe(spec, positions, positions + 10, held=np.arange(3)[None])
    robots = x[0, 0, 3:9].reshape(2, 3)
    assert np.allclose(robots[0], [0.5, 0.0, 1.0])
    assert np.allclose(robots[1], [0.0, 0.0, 0.0])


def test_single_rows_equal_the_batched_observation_and_kdtree_equals_dense():
    rng = np.random.default_rng(0)
    positions = rng.uniform(0, 8, (1, 60, 2))
    goals = rng.uniform(0, 8, (1, 60, 2))
    obstacles = np.array([[[4.0, 4.0, 0.5], [1.0, 6.0, 0.3]]])
    velocities = rng.normal(size=positions.shape)
    spec = ObservationSpec(n_obstacles=2, include_velocity=True)
    held = rng.permutation(60)[None]
    full = observe(spec, positions, goals, obstacles, velocities, held=held)
    for robot in (0, 17, 59):
        row = observe(spec, positions, goals, obstacles, velocities, rows=[robot], held=held[:, [robot]])
        assert np.allclose(row[0, 0], full[0, robot])
    limit = neighbors.DENSE_LIMIT
    try:
        neighbors.DENSE_LIMIT = 0
        assert np.allclose(observe(spec, positions, goals, obstacles, velocities, held=held), full)
    finally:
        neighbors.DENSE_LIMIT = limit


def test_coverage_counts_distinct_robots():
    goals = np.array([[0.0, 0.0], [0.15, 0.0]])
    one_robot_between = np.array([[0.075, 0.0], [5.0, 5.0]])
    assert coverage(one_robot_between, goals, goal_radius=0.1) == 0.5
    assert coverage(goals.copy(), goals, goal_radius=0.1) == 1.0
