"""Delayed graph filters: one message per robot per control step, and no waiting inside a step.

The exact filter of a layer, z_t = sigma(sum_{k<K} S_t^k x_t H_k + b), needs K - 1 exchanges
with the neighbours within step t (gpg_core.graph_filter). The delayed filter (delayed
aggregation: Tolstaya, Gama, Paulos, Pappas, Kumar, Ribeiro, CoRL 2019; Gama et al.) lets
the k-hop term arrive one step later per hop:

    y_{0,t} = x_t,    y_{k,t} = S_t y_{k-1,t-1}  (1 <= k < K),    z_t = sigma(sum_k y_{k,t} H_k + b),

so that y_{k,t} = S_t S_{t-1} ... S_{t-k+1} x_{t-k}: the k-hop neighbours' inputs of k steps
ago, carried along the graphs of the steps between. Robot n's y_{k,t} needs only its own row
of S_t and its neighbours' y_{k-1,t-1}, so each robot sends once per step its *message*
m_t = [y_{0,t}, ..., y_{K-2,t}] of every layer, and at step t + 1 uses whatever messages of
step t it has. A layer's input x_t is the layer before's output of the same step, computed
locally, so a network of layers l with K_l taps and F_l input features sends
sum_l (K_l - 1) F_l numbers a step (`message_size`: 50 for two layers of 2 taps on 18 and
32 features), whatever the number of layers.

Before anything is heard (the first step of a run: the previous messages are zeros) the hop
terms are zero, and they fill in over K - 1 steps; the batched rollout (`DelayedFilter`),
training (gpg_core.policy) and a robot alone (`LocalDelayedPass`) all start so. A neighbour
whose message of the step before did not come is left out of S_t's row and the row
reweighted over those heard (zero if none), as the exact filter's robot pass does.
"""
from __future__ import annotations

import numpy as np

from gpg_core.graph import GraphShift
from gpg_core.graph_filter import ACTIVATIONS, FilterWeights, shift

EXCHANGES = ("exact", "delayed")  # a policy's `exchange`: K - 1 rounds per step, or one delayed message


def message_layout(taps_per_layer: list[int], widths: list[int]) -> list[tuple[int, int]]:
    """(start, stop) of each layer's part of a message: layer l holds its K_l - 1 hop values y_0 .. y_{K_l-2},
    F_l each, one after the other (taps_per_layer: K_l; widths: F_l, the layer's input features)."""
    layout, start = [], 0
    for taps, width in zip(taps_per_layer, widths):
        stop = start + (taps - 1) * width
        layout.append((start, stop))
        start = stop
    return layout


def message_size(network) -> int:
    """Numbers in one robot's message of a step, sum_l (K_l - 1) F_l, of a network with `taps` (L arrays
    [K_l, F_l, F_{l+1}]: FilterWeights, or the torch GraphFilterPolicy)."""
    return sum((int(h.shape[0]) - 1) * int(h.shape[1]) for h in network.taps)


def delayed_layers(taps: list, biases: list, sigma, concatenate, observation, heard):
    """One step of the delayed network, for numpy arrays or torch tensors alike: (mean action [..., 2],
    message [..., M]) from observation [..., F] and `heard` [..., M], the neighbours' messages of the step
    before through this step's row of S, sum_j S_t[n, j] m_{t-1, j} (every layer's y_{k-1,t-1}, shifted once).

    taps: L arrays [K_l, F_l, F_{l+1}]; biases: L arrays [F_{l+1}]; sigma between layers; concatenate joins a
    list of arrays along the last axis."""
    layout = message_layout([int(h.shape[0]) for h in taps], [int(h.shape[1]) for h in taps])
    z, parts = observation, []
    for layer, (h, bias, (start, _)) in enumerate(zip(taps, biases, layout)):
        width = h.shape[1]
        hops = [z] + [heard[..., start + (k - 1) * width: start + k * width] for k in range(1, h.shape[0])]
        parts.extend(hops[:-1])
        z = sum(y @ tap for y, tap in zip(hops, h)) + bias
        if layer < len(taps) - 1:
            z = sigma(z)
    return z, (concatenate(parts) if parts else observation[..., :0])


def delayed_forward(weights: FilterWeights, observation: np.ndarray, heard: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`delayed_layers` of a network's weights in numpy: (mean [..., 2], message [..., M])."""
    return delayed_layers(weights.taps, weights.biases, ACTIVATIONS[weights.activation],
                          lambda parts: np.concatenate(parts, axis=-1), observation, heard)


class DelayedFilter:
    """The delayed network over a batch of swarms, with the messages of the step before as its state: called
    like `Policy.act` (observation [B, N, F] and this step's graph -> mean action [B, N, 2]), once per step.

    Every robot's row uses only its neighbours' messages of the step before, so the batch equals each
    robot's `LocalDelayedPass` given the same messages (tests/test_delayed_filter.py)."""

    def __init__(self, weights: FilterWeights):
        self.weights = weights
        self.messages: np.ndarray | None = None  # [B, N, M] of the step before (None: the first step, zeros)

    def __call__(self, observation: np.ndarray, graph: GraphShift) -> np.ndarray:
        if self.messages is None or self.messages.shape[:2] != observation.shape[:2]:
            self.messages = np.zeros(observation.shape[:2] + (message_size(self.weights),))
        mean, self.messages = delayed_forward(self.weights, observation, shift(graph, self.messages))
        return mean


class LocalDelayedPass:
    """Robot n's share of `DelayedFilter`: one step from its observation, its row of S_t and the messages of
    the step before it heard; `message` is what it sends for the next step.

    Args:
        weights: the filter network.
        own_input: [F] this robot's observation.
        neighbour_weights: {neighbour id: S_t[n, j]}.
        heard: {robot id: its message [M] of the step before}; neighbours without one are left out and the
            row reweighted over those heard (their ids are in `missed`).
    """

    def __init__(self, weights: FilterWeights, own_input: np.ndarray, neighbour_weights: dict[int, float],
                 heard: dict[int, np.ndarray]):
        if own_input.shape != (weights.input_size,):
            raise ValueError(f"got observation of shape {own_input.shape}, expected ({weights.input_size},)")
        size = message_size(weights)
        present = {j: w for j, w in neighbour_weights.items() if j in heard}
        self.missed = [j for j in neighbour_weights if j not in heard]
        total = sum(present.values())
        mixed = np.zeros(size)
        for j, w in present.items():
            message = np.asarray(heard[j], dtype=np.float64)
            if message.shape != (size,):
                raise ValueError(f"robot {j}'s message has shape {message.shape}, expected ({size},)")
            mixed = mixed + (w / total) * message
        self._mean, self.message = delayed_forward(weights, own_input.astype(np.float64), mixed)

    def mean_action(self) -> np.ndarray:
        return self._mean
