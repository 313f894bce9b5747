"""The shipped policies still solve held-back random scenarios of the size they were trained on."""
from pathlib import Path

import pytest

from gpg_core.policy import GraphFilterPolicy
from gpg_core.policy_folder import load_policy
from gpg_core.rewards import RewardWeights
from gpg_core.training import VALIDATION_SEED, rollout
from gpg_core.world import RandomScenarioSpec, World

POLICIES = Path(__file__).resolve().parents[1] / "policies"
HELD_BACK_SEED = 2024  # neither a training iteration's seed nor the validation seed
assert HELD_BACK_SEED != VALIDATION_SEED


@pytest.mark.parametrize(
    "name, obstacles, least_coverage",
    [("single_integrator", 0, 0.95), ("double_integrator", 0, 0.95), ("single_integrator_obstacles", 3, 0.8),
     ("single_integrator_delayed", 0, 0.95)],
)
def test_shipped_policy_covers_held_back_five_robot_scenarios(name, obstacles, least_coverage):
    policy = load_policy(POLICIES / name)
    world = World(policy.config.dynamics)
    world.reset(seed=HELD_BACK_SEED, batch=32, num_robots=5, random_spec=RandomScenarioSpec(num_obstacles=obstacles))
    run = rollout(GraphFilterPolicy.from_weights(policy.weights, policy.exchange), policy.config, world, 150, RewardWeights(), None,
                  shield=True)
    assert run.final_coverage >= least_coverage
    assert run.collision_rate == 0.0


@pytest.mark.parametrize("shape", ["ring", "chevron", "two_groups"])
def test_single_integrator_policy_covers_a_shuffled_formation_within_capt_time(shape):
    """Zero-shot on 40 robots, goal list in random order: every goal covered, no collision, and
    within 1.5 x the CAPT makespan (a swarm that starts connected plans CAPT's own assignment)."""
    from gpg_core.evaluation import evaluate
    from gpg_core.formations import formation_scenario

    policy = load_policy(POLICIES / "single_integrator")
    run = evaluate(policy, formation_scenario(shape, 40, "F2").with_goals_shuffled(7), max_time=40.0)
    assert run.metrics["final_coverage"] == 1.0
    assert run.metrics["collisions"] == 0
    assert run.metrics["time_ratio"] <= 1.5, run.metrics
