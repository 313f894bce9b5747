"""Shared fixtures: a small random policy folder and scenario builders."""
from __future__ import annotations

import numpy as np
import pytest

from gpg_core.formations import formation_scenario
from gpg_core.graph_filter import FilterWeights
from gpg_core.policy_folder import ControllerConfig, Policy


def random_weights(input_size: int, hidden: int = 8, layers: int = 2, taps: int = 3, seed: int = 0) -> FilterWeights:
    rng = np.random.default_rng(seed)
    sizes = [input_size] + [hidden] * (layers - 1) + [2]
    return FilterWeights(
        taps=[rng.normal(0, 0.5, (taps, a, b)) for a, b in zip(sizes[:-1], sizes[1:])],
        biases=[rng.normal(0, 0.1, b) for b in sizes[1:]],
        log_std=np.full(2, -1.0),
    )


@pytest.fixture
def random_policy_folder(tmp_path):
    config = ControllerConfig()
    folder = tmp_path / "policy"
    Policy(config, random_weights(config.observation.size), {"note": "random weights for tests"}).save(folder)
    return folder


@pytest.fixture
def small_scenario():
    return formation_scenario("ring", 9, "F1")
