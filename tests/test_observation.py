import numpy as np

from gpg_core import neighbors
from gpg_core.metrics import coverage
from gpg_core.observation import ObservationSpec, claimed_by_others, empty_goal_memory, observe, saturate


def test_saturation_is_linear_near_and_a_direction_far():
    assert np.allclose(saturate(np.array([0.3, -0.4]), 1.0), [0.3, -0.4])
    assert np.allclose(saturate(np.array([30.0, -40.0]), 1.0), [0.6, -0.8])


def test_greedy_claims_by_hand():
    # Robot 0 observes; robot 1 stands on goal 0, robot 2 is nearest to goal 2.
    costs = np.array([[1.0, 2.0, 3.0], [0.0, 5.0, 5.0], [4.0, 4.0, 0.5]])
    assert claimed_by_others(costs).tolist() == [True, False, True]
    costs[1] = np.inf  # robot 1 not sensed
    assert claimed_by_others(costs).tolist() == [False, False, True]


def test_a_robot_does_not_target_a_goal_another_robot_stands_on():
    spec = ObservationSpec(n_goals=2, n_robots=1, claim_robots=2)
    positions = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    goals = np.array([[[1.0, 0.0], [0.0, 3.0]]])  # goal 0 is held by robot 1
    x = observe(spec, positions, goals)
    first_goal = x[0, 0, :2]
    assert np.allclose(first_goal, [0.0, 1.0])  # saturated direction to goal 1
    plain = observe(ObservationSpec(n_goals=2, n_robots=1, goal_selection="nearest"), positions, goals)
    assert np.allclose(plain[0, 0, :2], [1.0, 0.0])  # the paper's rule still points at goal 0


def test_robots_beyond_the_sensing_radius_are_padding():
    spec = ObservationSpec(n_goals=1, n_robots=2, sense_radius=1.0)
    positions = np.array([[[0.0, 0.0], [0.5, 0.0], [5.0, 0.0]]])
    x = observe(spec, positions, positions + 10)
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
    full = observe(spec, positions, goals, obstacles, velocities)
    for robot in (0, 17, 59):
        assert np.allclose(observe(spec, positions, goals, obstacles, velocities, rows=[robot])[0, 0], full[0, robot])
    limit = neighbors.DENSE_LIMIT
    try:
        neighbors.DENSE_LIMIT = 0
        assert np.allclose(observe(spec, positions, goals, obstacles, velocities), full)
    finally:
        neighbors.DENSE_LIMIT = limit


def test_coverage_counts_distinct_robots():
    goals = np.array([[0.0, 0.0], [0.15, 0.0]])
    one_robot_between = np.array([[0.075, 0.0], [5.0, 5.0]])
    assert coverage(one_robot_between, goals, goal_radius=0.1) == 0.5
    assert coverage(goals.copy(), goals, goal_radius=0.1) == 1.0


def test_a_goal_seen_held_stays_remembered_when_the_crowd_hides_its_holder():
    # Step 1: robot 3 stands on goal A, 2 m away, and robot 0 sees it. Step 2: two
    # robots come close to robot 0; with claim_robots = 2 robot 3 is no longer one of
    # the robots it takes into account, so A must stay remembered as held, not be
    # taken for free again (robots used to circle back to such goals for ever).
    spec = ObservationSpec(n_goals=2, n_robots=1, claim_robots=2)
    goal_a = [2.0, 0.0]
    goals = np.array([[goal_a, [0.0, -2.5], [0.0, 3.0], [-3.0, 0.0]]])
    before = np.array([[[0.0, 0.0], [-9.0, 9.0], [9.0, 9.0], goal_a]])
    after = np.array([[[0.0, 0.0], [-0.5, 0.2], [0.0, 0.5], goal_a]])
    memory = empty_goal_memory(spec, 1, 4)
    observe(spec, before, goals, memory=memory)
    assert 0 in memory.held[0, 0]
    x = observe(spec, after, goals, memory=memory)
    candidates = x[0, 0, :6].reshape(2, 3)
    towards_a = saturate(np.array(goal_a), spec.feature_scale)
    assert not any(c[2] == 1.0 and np.allclose(c[:2], towards_a) for c in candidates)
    assert 0 in memory.held[0, 0]
