"""Polynomial graph filters in numpy: the deployable form of the policy.

A layer is the graph filter of the paper followed by a pointwise nonlinearity,

    Z_out = sigma( sum_{k=0}^{K-1} S^k Z H_k + b ),

with Z: [N, F] node signals, H_k: [F, G] filter taps, b: [G]. The last layer
has no nonlinearity and G = 2: it is the mean of the Gaussian policy, in units
of v_max (single integrator) or a_max (point mass).

`LocalFilterPass` is robot n's share of the same computation. It needs only
its own input row and, hop by hop, the values y^{k-1}_j = [S^{k-1} Z]_j of its
neighbours j:  y^k_n = sum_j S_nj y^{k-1}_j.  One exchange per tap beyond the
first, so sum_l (K_l - 1) exchanges per control step. This file imports no
torch: the robot agent runs it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gpg_core.graph import GraphShift
from gpg_core.neighbors import gather_rows

ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}


@dataclass
class FilterWeights:
    """Weights of an L-layer graph filter network.

    Attributes:
        taps: L arrays H of shape [K_l, F_l, F_{l+1}].
        biases: L arrays b of shape [F_{l+1}].
        log_std: [2] log standard deviation of the Gaussian policy (action units).
        activation: name of sigma, a key of ACTIVATIONS.
    """

    taps: list[np.ndarray]
    biases: list[np.ndarray]
    log_std: np.ndarray = field(default_factory=lambda: np.zeros(2))
    activation: str = "tanh"

    @property
    def num_layers(self) -> int:
        return len(self.taps)

    @property
    def input_size(self) -> int:
        return int(self.taps[0].shape[1])

    @property
    def exchange_rounds(self) -> int:
        """Neighbour exchanges per forward pass: sum_l (K_l - 1)."""
        return sum(h.shape[0] - 1 for h in self.taps)

    def save(self, path: str | Path) -> None:
        arrays = {f"layer{l}_taps": h for l, h in enumerate(self.taps)}
        arrays.update({f"layer{l}_bias": b for l, b in enumerate(self.biases)})
        np.savez(path, log_std=self.log_std, activation=np.array(self.activation), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "FilterWeights":
        with np.load(path, allow_pickle=False) as data:
            layers = sum(1 for key in data.files if key.endswith("_taps"))
            return cls(
                taps=[data[f"layer{l}_taps"].astype(np.float64) for l in range(layers)],
                biases=[data[f"layer{l}_bias"].astype(np.float64) for l in range(layers)],
                log_std=data["log_std"].astype(np.float64),
                activation=str(data["activation"]),
            )


def shift(graph: GraphShift, signal: np.ndarray) -> np.ndarray:
    """S x for sparse S: [B, N, k] graph and [B, N, F] signal -> [B, N, F]."""
    return np.einsum("bqk,bqkf->bqf", graph.weight, gather_rows(signal, graph.index))


def graph_filter(graph: GraphShift, signal: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """sum_k S^k X H_k: [B, N, F] signal, [K, F, G] taps -> [B, N, G]."""
    power = signal
    out = power @ taps[0]
    for tap in taps[1:]:
        power = shift(graph, power)
        out = out + power @ tap
    return out


def policy_mean(weights: FilterWeights, graph: GraphShift, observation: np.ndarray) -> np.ndarray:
    """Centralised forward pass in numpy: [B, N, F] observation -> [B, N, 2] mean action."""
    sigma = ACTIVATIONS[weights.activation]
    z = observation
    for layer, (taps, bias) in enumerate(zip(weights.taps, weights.biases)):
        z = graph_filter(graph, z, taps) + bias
        if layer < weights.num_layers - 1:
            z = sigma(z)
    return z


class LocalFilterPass:
    """Robot n's row of the forward pass, computed from neighbour messages.

    Use: while not `done`: send `outgoing()`, collect neighbours' vectors for
    `current_round` and call `absorb(received)`. Then `mean_action()`.

    Args:
        weights: the filter network.
        own_input: [F] this robot's observation.
        neighbour_weights: {neighbour id: S_nj} (this robot's row of S).
    """

    def __init__(self, weights: FilterWeights, own_input: np.ndarray, neighbour_weights: dict[int, float]):
        if own_input.shape != (weights.input_size,):
            raise ValueError(f"got observation of shape {own_input.shape}, expected ({weights.input_size},)")
        self.weights = weights
        self.neighbour_weights = dict(neighbour_weights)
        self.missed: dict[tuple[int, int], list[int]] = {}
        self._sigma = ACTIVATIONS[weights.activation]
        self._layer = 0
        self._start_layer(own_input.astype(np.float64))

    def _start_layer(self, z: np.ndarray) -> None:
        self._powers = [z]  # y^0 .. y^hop of the current layer
        self._finish_layer_if_local()

    def _finish_layer_if_local(self) -> None:
        while self._layer < self.weights.num_layers and len(self._powers) == self.weights.taps[self._layer].shape[0]:
            taps, bias = self.weights.taps[self._layer], self.weights.biases[self._layer]
            z = sum(p @ h for p, h in zip(self._powers, taps)) + bias
            self._layer += 1
            if self._layer < self.weights.num_layers:
                self._powers = [self._sigma(z)]
            else:
                self._output = z
                return

    @property
    def done(self) -> bool:
        return self._layer >= self.weights.num_layers

    @property
    def current_round(self) -> tuple[int, int]:
        """(layer, hop) of the next exchange; hop counts from 1."""
        return self._layer, len(self._powers)

    def outgoing(self) -> np.ndarray:
        """The vector y^{hop-1} this robot sends its neighbours this round."""
        return self._powers[-1]

    def absorb(self, received: dict[int, np.ndarray]) -> None:
        """y^hop = sum_j S_nj y^{hop-1}_j over the neighbours heard.

        A neighbour that was not heard is left out and the row of S is
        reweighted over those that were (all zero if none), and counted in
        `missed`.
        """
        heard = {j: w for j, w in self.neighbour_weights.items() if j in received}
        missing = [j for j in self.neighbour_weights if j not in received]
        if missing:
            self.missed[self.current_round] = missing
        total = sum(heard.values())
        value = np.zeros_like(self._powers[-1])
        for j, w in heard.items():
            value = value + (w / total) * np.asarray(received[j], dtype=np.float64)
        self._powers.append(value)
        self._finish_layer_if_local()

    def mean_action(self) -> np.ndarray:
        if not self.done:
            raise RuntimeError(f"forward pass unfinished at round {self.current_round}")
        return self._output
