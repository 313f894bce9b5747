"""The delayed filter (one message per robot per step): its equation, and its batched, per-robot and torch
forms agreeing step after step on moving swarms."""
import numpy as np
import pytest
import torch

from gpg_core.delayed_filter import DelayedFilter, LocalDelayedPass, message_size
from gpg_core.graph import graph_shift
from gpg_core.graph_filter import policy_mean
from gpg_core.policy import GraphFilterPolicy, dense_shift, sparse_shift
from tests.conftest import random_weights


def _moving_swarm(rng, robots, steps, k, radius):
    """Positions [T, 1, N, 2] of robots drifting 0.1 m a step, and each step's graph."""
    positions = [rng.uniform(0, 5, (1, robots, 2))]
    for _ in range(steps - 1):
        positions.append(positions[-1] + rng.normal(0, 0.1, (1, robots, 2)))
    return positions, [graph_shift(p, k, radius) for p in positions]


def _per_robot_steps(weights, observations, graphs):
    """Every robot's LocalDelayedPass, step by step, each given the messages its neighbours sent the step before."""
    robots = observations[0].shape[1]
    sent = {}  # robot -> its message of the step before
    means = []
    for observation, graph in zip(observations, graphs):
        passes = []
        for n in range(robots):
            row = {int(j): float(w) for j, w in zip(graph.index[0, n], graph.weight[0, n]) if w > 0}
            passes.append(LocalDelayedPass(weights, observation[0, n], row, {j: sent[j] for j in row if j in sent}))
        sent = {n: p.message for n, p in enumerate(passes)}
        means.append(np.stack([p.mean_action() for p in passes])[None])
    return means


def test_per_robot_and_torch_delayed_steps_equal_the_batched_ones_on_moving_swarms():
    rng = np.random.default_rng(3)
    for trial in range(12):
        robots, features, steps = int(rng.integers(2, 25)), int(rng.integers(3, 10)), 8
        weights = random_weights(features, hidden=int(rng.integers(2, 12)), layers=int(rng.integers(1, 4)),
                                 taps=int(rng.integers(1, 5)), seed=trial)
        _, graphs = _moving_swarm(rng, robots, steps, int(rng.integers(1, 5)), float(rng.uniform(1.0, 4.0)))
        observations = [rng.normal(size=(1, robots, features)) for _ in range(steps)]
        batched = DelayedFilter(weights)
        expected = [batched(x, g) for x, g in zip(observations, graphs)]
        assert batched.messages.shape == (1, robots, message_size(weights))
        for got, want in zip(_per_robot_steps(weights, observations, graphs), expected):
            assert np.max(np.abs(got - want)) < 1e-12
        policy = GraphFilterPolicy.from_weights(weights, exchange="delayed")
        for shift_of in (sparse_shift, dense_shift):
            messages = None
            with torch.no_grad():
                for x, g, want in zip(observations, graphs, expected):
                    mean, messages = policy.delayed_step(torch.from_numpy(x), shift_of(torch.from_numpy(g.index),
                                                         torch.from_numpy(g.weight)), messages)
                    assert np.max(np.abs(mean.numpy() - want)) < 1e-12


def test_the_k_hop_term_is_the_input_of_k_steps_ago_carried_along_the_graphs_between():
    # one linear layer of K = 3 taps: z_t = x_t H0 + S_t x_{t-1} H1 + S_t S_{t-1} x_{t-2} H2 (zero before t = 0)
    rng = np.random.default_rng(5)
    robots, features = 7, 3
    weights = random_weights(features, hidden=4, layers=1, taps=3, seed=1)
    _, graphs = _moving_swarm(rng, robots, 6, 2, 3.0)
    dense = [g.dense(robots)[0] for g in graphs]
    inputs = [rng.normal(size=(1, robots, features)) for _ in graphs]
    delayed = DelayedFilter(weights)
    (h0, h1, h2), bias = weights.taps[0], weights.biases[0]
    for t, (x, g) in enumerate(zip(inputs, graphs)):
        want = x[0] @ h0 + bias
        if t >= 1:
            want = want + dense[t] @ inputs[t - 1][0] @ h1
        if t >= 2:
            want = want + dense[t] @ dense[t - 1] @ inputs[t - 2][0] @ h2
        assert np.allclose(delayed(x, g)[0], want, atol=1e-12)


def test_a_swarm_standing_still_sees_the_exact_filter_once_every_hop_has_arrived():
    rng = np.random.default_rng(11)
    weights = random_weights(5, hidden=6, layers=3, taps=3, seed=2)  # sum_l (K_l - 1) = 6 steps to fill
    positions = rng.uniform(0, 4, (1, 12, 2))
    graph = graph_shift(positions, 3, 3.0)
    observation = rng.normal(size=(1, 12, 5))
    delayed = DelayedFilter(weights)
    means = [delayed(observation, graph) for _ in range(7)]
    exact = policy_mean(weights, graph, observation)
    assert np.max(np.abs(means[5] - exact)) > 1e-6  # still filling at step 5
    assert np.max(np.abs(means[6] - exact)) < 1e-12


def test_a_neighbour_whose_message_did_not_come_is_left_out_and_named():
    weights = random_weights(3, hidden=4, layers=1, taps=2, seed=4)
    local = LocalDelayedPass(weights, np.ones(3), {4: 0.5, 9: 0.5}, {4: np.full(3, 2.0)})
    assert local.missed == [9]
    expected = np.ones(3) @ weights.taps[0][0] + np.full(3, 2.0) @ weights.taps[0][1] + weights.biases[0]
    assert np.allclose(local.mean_action(), expected)
    assert np.allclose(local.message, np.ones(3))  # the next step's hop value: its own input
    with pytest.raises(ValueError, match="robot 4's message has shape"):
        LocalDelayedPass(weights, np.ones(3), {4: 1.0}, {4: np.ones(5)})


def test_gpg_train_delayed_makes_a_delayed_policy_folder_that_gpg_eval_rolls_out(tmp_path, capsys):
    import json

    from gpg_core.cli import eval as eval_cli
    from gpg_core.cli import train as train_cli
    from gpg_core.formations import formation_scenario
    from gpg_core.policy_folder import load_policy
    from gpg_core.scenario import save_scenario

    out = tmp_path / "delayed"
    assert train_cli.main(["--robots", "3", "--time-budget", "60", "--out", str(out), "--episodes", "8", "--repeats", "4",
                           "--episode-steps", "10", "--threads", "1", "--max-iterations", "2", "--taps", "2",
                           "--exchange", "delayed", "--quiet"]) == 0
    description = json.loads((out / "policy.json").read_text())
    assert description["filter"]["exchange"] == "delayed" and description["filter"]["exchange_rounds"] == 1
    policy = load_policy(out)
    assert policy.exchange == "delayed" and policy.training["exchange"] == "delayed"
    from gpg_core.cli import card as card_cli

    assert card_cli.main([str(out)]) == 0
    assert "each robot sends one feature message per step" in (out / "MODEL_CARD.md").read_text()
    scenario = tmp_path / "ring.json"
    save_scenario(formation_scenario("ring", 6, "F1"), scenario)
    assert eval_cli.main(["--policy", str(out), "--scenario", str(scenario), "--max-time", "3", "--no-plots",
                          "--out", str(tmp_path / "eval")]) == 0
    summary = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert summary["totals"]["collisions"] == 0
    assert eval_cli.main(["--policy", str(out), "--scenario", str(scenario), "--max-time", "3", "--no-plots",
                          "--out", str(tmp_path / "eval2"), "--kill", "1:1.0", "--loss", "0.2"]) == 0  # robot by robot


def test_training_recomputes_the_delayed_means_the_rollout_acted_on():
    """log_probs replays the delayed filter step by step: for a deterministic rollout (actions = means) every
    action is the mode of its recomputed Gaussian."""
    from gpg_core.policy_folder import ControllerConfig
    from gpg_core.rewards import RewardWeights
    from gpg_core.training import log_probs, rollout
    from gpg_core.world import RandomScenarioSpec, World

    config = ControllerConfig()
    policy = GraphFilterPolicy.from_weights(random_weights(config.observation.size, hidden=8, layers=2, taps=3, seed=9),
                                            exchange="delayed")
    world = World(config.dynamics)
    world.reset(seed=5, batch=4, num_robots=5, random_spec=RandomScenarioSpec())
    batch = rollout(policy, config, world, 12, RewardWeights(), None)
    with torch.no_grad():
        got = log_probs(policy, batch)
    mode = policy.normal(batch.actions).log_prob(batch.actions).sum(dim=-1)
    assert torch.allclose(got, mode, atol=1e-9)
    exact = GraphFilterPolicy.from_weights(policy.to_weights())  # the same weights, every hop within the step
    with torch.no_grad():
        assert not torch.allclose(log_probs(exact, batch), mode, atol=1e-3)


def test_a_delayed_policy_is_refused_where_it_cannot_run_yet_in_one_sentence(tmp_path):
    import json

    from gpg_core.policy_folder import ControllerConfig, Policy, PolicyError, load_policy

    config = ControllerConfig()
    folder = Policy(config, random_weights(config.observation.size, taps=2), {}, "delayed").save(tmp_path / "p")
    policy = load_policy(folder)
    with pytest.raises(ValueError, match="use actor"):
        policy.act(np.zeros((1, 1, config.observation.size)), graph_shift(np.zeros((1, 1, 2)), 3, 3.0))
    description = json.loads((folder / "policy.json").read_text())
    description["filter"]["exchange"] = "sometimes"
    (folder / "policy.json").write_text(json.dumps(description))
    with pytest.raises(PolicyError, match="filter.exchange is 'sometimes', expected one of exact, delayed"):
        load_policy(folder)


def test_per_robot_delayed_controllers_reproduce_the_batched_rollout_through_goal_changes():
    """Lockstep exactness of the delayed mode (one feature message per step): each robot on its own
    RobotController, taking the feature messages of the step before and the assignment's of the round before,
    moves as gpg-eval's batched rollout, with spares, and with a new goal list at an odd step (a new epoch)."""
    import dataclasses
    from pathlib import Path

    from gpg_core.evaluation import evaluate
    from gpg_core.formations import formation_scenario
    from gpg_core.policy_folder import load_policy

    shipped = load_policy(Path(__file__).resolve().parents[1] / "policies" / "single_integrator")
    policy = dataclasses.replace(shipped, exchange="delayed")
    ring = formation_scenario("ring", 10, "F1").with_goals_shuffled(3)
    grid = formation_scenario("grid", 10, "F2").with_goals_shuffled(4)
    spares = dataclasses.replace(ring, goals=ring.goals[:8], name="ring-10-robots-8-goals",
                                 goal_changes=[(4.1, grid.goals[:8])])
    for scenario in (ring, spares):
        batched = evaluate(policy, scenario, max_time=9.0, hold_time=1e9)
        robots = evaluate(policy, scenario, max_time=9.0, hold_time=1e9, per_robot=True)
        assert np.abs(batched.positions - robots.positions).max() < 1e-9, scenario.name
        assert list(robots.goals_held) != list(range(len(scenario.goals))), scenario.name  # not the start convention

