import numpy as np
import pytest

from gpg_core.formations import FORMATION_GAPS, SHAPES, formation_scenario, obstacle_scenario
from gpg_core.scenario import ScenarioError, closest_pair, load_scenario, save_scenario


@pytest.mark.parametrize("shape", SHAPES)
def test_formations_keep_goals_apart_and_move_away_with_distance(shape):
    centres = []
    for distance in FORMATION_GAPS:
        scenario = formation_scenario(shape, 60, distance)
        scenario.validate()
        assert scenario.goals.shape == (60, 2)
        assert closest_pair(scenario.goals)[2] >= 1.0 - 1e-9
        assert closest_pair(scenario.starts)[2] >= 0.5 - 1e-9
        centres.append(np.linalg.norm(scenario.goals.mean(axis=0) - scenario.starts.mean(axis=0)))
    assert centres[0] < centres[1] < centres[2]


def test_obstacles_stay_clear_of_starts_and_goals():
    scenario = obstacle_scenario("grid", 50, "F2", num_obstacles=5)
    scenario.validate()
    gap = np.linalg.norm(scenario.goals[:, None] - scenario.obstacles[None, :, :2], axis=-1) - scenario.obstacles[:, 2]
    assert gap.min() > 0.1


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_scenario_files_round_trip(tmp_path, suffix):
    scenario = obstacle_scenario("ring", 20, "F1", num_obstacles=2)
    loaded = load_scenario(save_scenario(scenario, tmp_path / f"s{suffix}"))
    assert loaded.name == scenario.name
    assert np.allclose(loaded.starts, scenario.starts) and np.allclose(loaded.goals, scenario.goals)
    assert np.allclose(loaded.obstacles, scenario.obstacles)


def test_a_start_inside_an_obstacle_is_rejected(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("starts: [[0, 0], [2, 0]]\ngoals: [[0, 5], [2, 5]]\nobstacles: [[2.2, 0, 0.5]]\n")
    with pytest.raises(ScenarioError, match="start 1 overlaps obstacle 0"):
        load_scenario(path)
