"""The communication graph and its shift operator S, stored sparsely.

Robot n is linked to its k nearest robots within the communication radius
(the paper's edge rule with a fixed neighbour count). The shift operator is
the row-normalised adjacency, S = D^-1 A: [S x]_n is the mean of x over n's
neighbours, so each robot computes its own row from its own neighbour list.
S is kept as (index, weight) of shape [B, N, k]; S x costs O(N k), never N^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpg_core.neighbors import nearest_within


@dataclass
class GraphShift:
    """Sparse rows of S: S[b, n, index[b, n, j]] = weight[b, n, j].

    Attributes:
        index: [B, Q, k] int64 neighbour ids (0 where weight is 0).
        weight: [B, Q, k] float64, 1 / degree for real neighbours, 0 for padding.
    """

    index: np.ndarray
    weight: np.ndarray

    def dense(self, num_robots: int) -> np.ndarray:
        """[B, Q, N] dense S, for tests and small checks only."""
        batch, rows, _ = self.index.shape
        matrix = np.zeros((batch, rows, num_robots))
        b, q = np.meshgrid(np.arange(batch), np.arange(rows), indexing="ij")
        np.add.at(matrix, (b[..., None], q[..., None], self.index), self.weight)
        return matrix


def graph_shift(
    positions: np.ndarray, k: int, comm_radius: float, rows: np.ndarray | None = None
) -> GraphShift:
    """Row-normalised k-nearest-within-radius shift operator.

    Args:
        positions: [B, N, 2] robot positions, m.
        k: neighbours per robot (paper: 1, 2, 3 for 3, 5, 10 robots).
        comm_radius: robots farther apart than this are never linked, m.
        rows: robots whose rows are wanted (default all).
    """
    num_robots = positions.shape[1]
    rows = np.arange(num_robots) if rows is None else np.asarray(rows, dtype=np.int64)
    near = nearest_within(positions[:, rows], positions, k, comm_radius, exclude=rows)
    degree = near.valid.sum(axis=-1, keepdims=True)
    weight = near.valid / np.maximum(degree, 1)
    return GraphShift(near.index, weight.astype(np.float64))
