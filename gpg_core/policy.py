"""Torch policies for training: the GCN of graph filters and the fully connected baseline.

`graph_filter_torch` is the same equation as `graph_filter.graph_filter`,
sum_k S^k X H_k, written for autograd; `GraphFilterPolicy` is a thin module
around it. The VPG baseline of the paper is a fully connected network applied
to each robot's own observation with shared weights: exactly a graph filter
network with one tap per layer (no neighbour term), so it shares the class,
the weight format and the deployment code.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
from torch import nn

from gpg_core.delayed_filter import EXCHANGES, delayed_layers, message_size
from gpg_core.graph_filter import FilterWeights


def shift_torch(index: torch.Tensor, weight: torch.Tensor, signal: torch.Tensor) -> torch.Tensor:
    """S x: index, weight [B, N, k]; signal [B, N, F] -> [B, N, F]."""
    batch, nodes, k = index.shape
    features = signal.shape[-1]
    gathered = torch.gather(
        signal, 1, index.reshape(batch, nodes * k, 1).expand(batch, nodes * k, features)
    ).reshape(batch, nodes, k, features)  # B x N x k x F
    return torch.einsum("bnk,bnkf->bnf", weight, gathered)


ShiftOperator = Callable[[torch.Tensor], torch.Tensor]


def sparse_shift(index: torch.Tensor, weight: torch.Tensor) -> ShiftOperator:
    """x -> S x with S as sparse rows (index, weight) [B, N, k]: O(N k), any N."""
    return lambda signal: shift_torch(index, weight, signal)


def dense_shift(index: torch.Tensor, weight: torch.Tensor) -> ShiftOperator:
    """x -> S x with S made dense [B, N, N] once: faster for the small N of training."""
    batch, nodes, _ = index.shape
    matrix = torch.zeros(batch, nodes, nodes, dtype=weight.dtype).scatter_add_(2, index, weight)
    return lambda signal: torch.bmm(matrix, signal)


def graph_filter_torch(apply_shift: ShiftOperator, signal: torch.Tensor, taps: torch.Tensor) -> torch.Tensor:
    """sum_k S^k X H_k: signal [B, N, F], taps [K, F, G] -> [B, N, G]."""
    power = signal
    out = power @ taps[0]
    for tap in taps[1:]:
        power = apply_shift(power)
        out = out + power @ tap
    return out


class GraphFilterPolicy(nn.Module):
    """Gaussian policy pi(a | x, S) = N(mu(x, S), diag(exp(log_std))^2).

    mu is L graph-filter layers, tanh between them, the last one linear to 2
    outputs. `taps` = K filter taps per layer (K = 1: fully connected, VPG).

    Args:
        input_size: observation features F.
        hidden: width of the hidden layers.
        layers: L.
        taps: K.
        init_log_std: initial log standard deviation (action units).
        exchange: "exact" (every hop within the step) or "delayed" (one message per step).
    """

    def __init__(self, input_size: int, hidden: int = 32, layers: int = 2, taps: int = 3, init_log_std: float = -0.5,
                 exchange: str = "exact"):
        super().__init__()
        if exchange not in EXCHANGES:
            raise ValueError(f"exchange {exchange!r}, expected one of {EXCHANGES}")
        self.exchange = exchange
        sizes = [input_size] + [hidden] * (layers - 1) + [2]
        self.taps = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in * taps)
            self.taps.append(nn.Parameter(torch.empty(taps, fan_in, fan_out, dtype=torch.float64).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.zeros(fan_out, dtype=torch.float64)))
        self.log_std = nn.Parameter(torch.full((2,), float(init_log_std), dtype=torch.float64))

    def mean(self, observation: torch.Tensor, apply_shift: ShiftOperator) -> torch.Tensor:
        """[B, N, F] observation and x -> S x -> [B, N, 2] mean action."""
        z = observation
        last = len(self.taps) - 1
        for layer, (taps, bias) in enumerate(zip(self.taps, self.biases)):
            z = graph_filter_torch(apply_shift, z, taps) + bias
            if layer < last:
                z = torch.tanh(z)
        return z

    def delayed_step(self, observation: torch.Tensor, apply_shift: ShiftOperator,
                     previous: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of the delayed network: [B, N, F] observation, x -> S_t x, and the messages [B, N, M] of
        the step before (None: the first step, zeros) -> (mean [B, N, 2], this step's messages [B, N, M])."""
        if previous is None:
            previous = observation.new_zeros(observation.shape[:-1] + (message_size(self),))
        return delayed_layers(list(self.taps), list(self.biases), torch.tanh, lambda parts: torch.cat(parts, dim=-1),
                              observation, apply_shift(previous))

    def distribution(self, observation: torch.Tensor, apply_shift: ShiftOperator) -> torch.distributions.Normal:
        return self.normal(self.mean(observation, apply_shift))

    def normal(self, mean: torch.Tensor) -> torch.distributions.Normal:
        """The Gaussian policy about `mean` [..., 2]."""
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))

    def to_weights(self) -> FilterWeights:
        return FilterWeights(
            taps=[t.detach().cpu().numpy().copy() for t in self.taps],
            biases=[b.detach().cpu().numpy().copy() for b in self.biases],
            log_std=self.log_std.detach().cpu().numpy().copy(),
            activation="tanh",
        )

    @classmethod
    def from_weights(cls, weights: FilterWeights, exchange: str = "exact") -> "GraphFilterPolicy":
        policy = cls(weights.input_size, hidden=weights.taps[0].shape[2], layers=weights.num_layers,
                     taps=weights.taps[0].shape[0], exchange=exchange)
        with torch.no_grad():
            for param, value in zip(policy.taps, weights.taps):
                param.copy_(torch.from_numpy(np.asarray(value, dtype=np.float64)))
            for param, value in zip(policy.biases, weights.biases):
                param.copy_(torch.from_numpy(np.asarray(value, dtype=np.float64)))
            policy.log_std.copy_(torch.from_numpy(np.asarray(weights.log_std, dtype=np.float64)))
        return policy
