"""Shared fixtures: a small random policy folder and scenario builders."""
from __future__ import annotations

import contextlib
import fcntl
import os
import random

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


DOMAIN_LOCKS = "/tmp/gpg_ros_test_domains"


@contextlib.contextmanager
def claimed_ros_domain():
    """Yield environment variables for a DDS domain id no other test on this machine holds.

    Each id is claimed with an exclusive lock on a file, held until the block
    ends, so parallel workers and parallel runs of the suite never meet; the
    variables also restrict discovery to localhost.
    """
    os.makedirs(DOMAIN_LOCKS, exist_ok=True)
    candidates = list(range(1, 200))  # FastDDS ports stay valid below 233
    random.shuffle(candidates)
    for domain in candidates:
        handle = open(os.path.join(DOMAIN_LOCKS, f"{domain}.lock"), "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield {"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RuntimeError("no free DDS domain id for this test")


@pytest.fixture
def ros_domain(monkeypatch):
    """This test's own DDS domain, set in os.environ (child processes inherit it)."""
    with claimed_ros_domain() as variables:
        for name, value in variables.items():
            monkeypatch.setenv(name, value)
        yield int(variables["ROS_DOMAIN_ID"])


# The modules whose tests run whole fleets over DDS (15-30 s each). They are collected first, so that the two
# workers start on them and the many short tests fill in at the end, instead of one worker finishing a 30 s run
# alone while the other idles.
FLEET_RUN_MODULES = ("test_ros_swarm.py", "test_ros_faults.py", "test_ros_bridge.py", "test_ros_agent.py",
                     "test_bag_analysis.py", "test_netlab.py")


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: item.path.name not in FLEET_RUN_MODULES)
