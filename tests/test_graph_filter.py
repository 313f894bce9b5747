import numpy as np
import torch

from gpg_core.graph import GraphShift, graph_shift
from gpg_core.graph_filter import LocalFilterPass, graph_filter, policy_mean
from gpg_core.policy import GraphFilterPolicy, dense_shift, sparse_shift
from tests.conftest import random_weights


def test_graph_filter_against_a_hand_computed_case():
    # Path graph 0 - 1 - 2, row-normalised: S = [[0,1,0],[.5,0,.5],[0,1,0]].
    shift = GraphShift(index=np.array([[[1, 0], [0, 2], [1, 0]]]), weight=np.array([[[1.0, 0.0], [0.5, 0.5], [1.0, 0.0]]]))
    x = np.array([[[1.0], [2.0], [4.0]]])
    taps = np.array([[[1.0]], [[10.0]], [[100.0]]])  # h0 = 1, h1 = 10, h2 = 100
    # S x = [2, 2.5, 2]; S^2 x = [2.5, 2, 2.5]  ->  z = x + 10 S x + 100 S^2 x
    expected = np.array([[[1 + 20 + 250], [2 + 25 + 200], [4 + 20 + 250]]])
    assert np.allclose(graph_filter(shift, x, taps), expected)


def test_graph_shift_rows_are_local_means():
    positions = np.array([[[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [10.0, 0.0]]])
    shift = graph_shift(positions, k=2, comm_radius=2.5)
    dense = shift.dense(4)[0]
    assert np.allclose(dense[0], [0, 1, 0, 0])  # robot 2 is 3 m away: beyond the radius
    assert np.allclose(dense[1], [0.5, 0, 0.5, 0])
    assert np.allclose(dense[2], [0, 1, 0, 0])
    assert np.allclose(dense[3], 0)  # isolated: S x = 0


def _exchange(weights, observation, shift):
    """Run every robot's LocalFilterPass, delivering each round's messages like the wire would."""
    batch, robots, _ = observation.shape
    assert batch == 1
    passes = []
    for n in range(robots):
        row = {int(j): float(w) for j, w in zip(shift.index[0, n], shift.weight[0, n]) if w > 0}
        passes.append(LocalFilterPass(weights, observation[0, n], row))
    rounds = 0
    while not passes[0].done:
        outbox = {n: p.outgoing() for n, p in enumerate(passes)}
        for p in passes:
            p.absorb({j: outbox[j] for j in p.neighbour_weights})
        rounds += 1
    assert rounds == weights.exchange_rounds
    return np.stack([p.mean_action() for p in passes])[None]


def test_per_robot_forward_equals_batched_forward_on_random_graphs():
    rng = np.random.default_rng(7)
    for trial in range(20):
        robots = int(rng.integers(2, 40))
        features = int(rng.integers(3, 12))
        weights = random_weights(features, hidden=int(rng.integers(2, 16)), layers=int(rng.integers(1, 4)),
                                 taps=int(rng.integers(1, 5)), seed=trial)
        positions = rng.uniform(0, 6, (1, robots, 2))
        shift = graph_shift(positions, k=int(rng.integers(1, 5)), comm_radius=float(rng.uniform(0.5, 4)))
        observation = rng.normal(size=(1, robots, features))
        batched = policy_mean(weights, shift, observation)
        distributed = _exchange(weights, observation, shift)
        assert np.max(np.abs(batched - distributed)) < 1e-5

        torch_policy = GraphFilterPolicy.from_weights(weights)
        index, weight = torch.from_numpy(shift.index), torch.from_numpy(shift.weight)
        with torch.no_grad():
            torch_sparse = torch_policy.mean(torch.from_numpy(observation), sparse_shift(index, weight)).numpy()
            torch_dense = torch_policy.mean(torch.from_numpy(observation), dense_shift(index, weight)).numpy()
        assert np.max(np.abs(torch_sparse - batched)) < 1e-5
        assert np.max(np.abs(torch_dense - batched)) < 1e-5


def test_a_missing_neighbour_is_left_out_and_counted():
    weights = random_weights(3, hidden=4, layers=1, taps=2)
    local = LocalFilterPass(weights, np.ones(3), {4: 0.5, 9: 0.5})
    local.absorb({4: np.full(3, 2.0)})  # 9 missed the deadline
    assert local.done
    assert local.missed == {(0, 1): [9]}
    expected = np.ones(3) @ weights.taps[0][0] + np.full(3, 2.0) @ weights.taps[0][1] + weights.biases[0]
    assert np.allclose(local.mean_action(), expected)
