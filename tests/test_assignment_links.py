"""Whom a robot listens to (gpg_core.assignment.links), against the rule written out plainly: robots drawn on a
lattice (many exact ties) and at random, one robot's links and every robot's alike."""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gpg_core.assignment.links import GOAL_LINK_RADIUS, GOAL_LINKS, links_of, possible_listeners
from gpg_core.neighbors import TIE_M

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def ordered(distance: np.ndarray, candidates: np.ndarray) -> list[int]:
    """The candidates by (distance rounded to TIE_M, id)."""
    return sorted(candidates.tolist(), key=lambda j: (np.round(distance[j] / TIE_M), j))


def links_by_the_rule(positions: np.ndarray, own: int, k: int, reach: float, target: np.ndarray) -> list[int]:
    """L(own): its k nearest within reach, then of the GOAL_LINKS + k + 1 robots nearest the target within
    GOAL_LINK_RADIUS, the first GOAL_LINKS within reach of it that are neither it nor among the k; -1 padded."""
    gap = np.linalg.norm(positions - positions[own], axis=1)
    near = ordered(gap, np.flatnonzero((gap <= reach) & (np.arange(len(positions)) != own)))[:k]
    extra = []
    if np.isfinite(target).all():
        to_goal = np.linalg.norm(positions - target, axis=1)
        looked_at = ordered(to_goal, np.flatnonzero(to_goal <= GOAL_LINK_RADIUS))[:GOAL_LINKS + k + 1]
        extra = [j for j in looked_at if j != own and j not in near and gap[j] <= reach][:GOAL_LINKS]
    return near + [-1] * (k - len(near)) + extra + [-1] * (GOAL_LINKS - len(extra))


def swarm(seed: int, count: int, lattice: bool) -> np.ndarray:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-4.0, 4.0, (count, 2))
    return np.round(positions / 0.5) * 0.5 if lattice else positions


@SETTINGS
@given(seed=st.integers(0, 10_000), count=st.integers(2, 40), lattice=st.booleans(), k=st.integers(1, 9),
       reach=st.floats(0.4, 5.0))
def test_links_are_the_k_nearest_within_reach_then_the_robots_at_the_goal(seed, count, lattice, k, reach):
    positions = swarm(seed, count, lattice)
    rng = np.random.default_rng(seed + 1)
    targets = positions[rng.integers(0, count, count)] + rng.normal(0.0, 0.2, (count, 2)) * (not lattice)
    targets[rng.random(count) < 0.2] = np.nan  # robots that hold no goal
    every = links_of(positions[None], np.arange(count)[None], k, reach, targets[None])[0]
    for own in range(count):
        expected = links_by_the_rule(positions, own, k, reach, targets[own])
        assert every[own].tolist() == expected
        alone = links_of(positions[None], np.array([[own]]), k, reach, targets[own][None, None])[0, 0]
        assert alone.tolist() == expected  # one robot (robot_agent) picks what the batched rows pick


@SETTINGS
@given(seed=st.integers(0, 10_000), count=st.integers(2, 40), lattice=st.booleans(), k=st.integers(1, 9),
       reach=st.floats(0.4, 5.0), sensing=st.floats(0.0, 4.0))
def test_every_robot_that_names_a_robot_among_its_links_is_a_possible_listener(seed, count, lattice, k, reach,
                                                                               sensing):
    positions = swarm(seed, count, lattice)
    sense_radius = reach + sensing
    named_by = links_of(positions[None], np.arange(count)[None], k, reach)[0, :, :k]
    for own in range(count):
        listeners = possible_listeners(own, positions, k, reach, sense_radius)
        gap = np.linalg.norm(positions - positions[own], axis=1)
        sensed = np.flatnonzero((gap <= sense_radius) & (np.arange(count) != own))
        by_the_rule = [int(j) for j in sensed if gap[j] <= reach
                       and (np.linalg.norm(positions[sensed] - positions[j], axis=1) < gap[j]).sum() - 1 < k]
        assert listeners == by_the_rule
        assert set(np.flatnonzero((named_by == own).any(axis=1)).tolist()) <= set(listeners)
