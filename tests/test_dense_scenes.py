import numpy as np
import pytest

from gpg_core.capt import capt_assignment
from gpg_core.dense_scenes import DENSE_KINDS, dense_scenario
from gpg_core.scenario import closest_pair


@pytest.mark.parametrize("kind", DENSE_KINDS)
def test_dense_scenes_keep_their_spacing_and_start_robots_among_or_near_their_goals(kind):
    scenario = dense_scenario(kind, 120, seed=3)
    scenario.validate()
    assert scenario.name == f"{kind}-120-s3"
    assert scenario.starts.shape == scenario.goals.shape == (120, 2)
    assert closest_pair(scenario.goals)[2] >= 1.0 - 1e-9
    assert closest_pair(scenario.starts)[2] >= 0.5 - 1e-9
    optimal = np.linalg.norm(scenario.goals[capt_assignment(scenario.starts, scenario.goals)] - scenario.starts, axis=1)
    as_listed = np.linalg.norm(scenario.goals - scenario.starts, axis=1)
    hint = 0.95 if kind == "halves" else 0.6  # mirrored halves: every pairing crosses the middle, about as far
    assert optimal.mean() < hint * as_listed.mean()  # listed in random order: robot n's goal n is no hint
    again = dense_scenario(kind, 120, seed=3)
    assert np.array_equal(again.starts, scenario.starts) and np.array_equal(again.goals, scenario.goals)
    assert not np.array_equal(dense_scenario(kind, 120, seed=4).goals, scenario.goals) or kind == "two_lines"
