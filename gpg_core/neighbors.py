"""k-nearest neighbour search within a radius, batched, in numpy.

One rule serves every "n nearest within r" in the method: graph neighbours,
sensed robots, candidate goals and obstacles. Small problems use a dense
distance matrix; large ones (N in the hundreds or thousands) use a KD-tree so
that no N x N array is ever built.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DENSE_LIMIT = 65_536  # B * Q * R entries above which the KD-tree path is used (no N x N at large N)


@dataclass
class Neighbors:
    """Result of `nearest_within`, sorted by distance (ties by index).

    Attributes:
        index: [B, Q, k] int64 indices into the reference set (0 where invalid).
        distance: [B, Q, k] metres (inf where invalid).
        valid: [B, Q, k] bool, False for padding when fewer than k are in range.
    """

    index: np.ndarray
    distance: np.ndarray
    valid: np.ndarray


def nearest_within(
    query: np.ndarray,
    reference: np.ndarray,
    k: int,
    radius: float = np.inf,
    exclude: np.ndarray | None = None,
) -> Neighbors:
    """The k nearest reference points of each query point within `radius`.

    Args:
        query: [B, Q, 2] positions, m.
        reference: [B, R, 2] positions, m.
        k: neighbours wanted per query point (padded with invalid entries).
        radius: only points at distance <= radius count, m.
        exclude: [Q] index into the reference set that query q must not return
            (its own index when queries are robots looking for other robots).
    """
    if query.ndim != 3 or reference.ndim != 3 or query.shape[-1] != 2 or reference.shape[-1] != 2:
        raise ValueError(f"got query {query.shape} and reference {reference.shape}, expected [B, Q, 2] and [B, R, 2]")
    batch, num_query, _ = query.shape
    num_ref = reference.shape[1]
    if exclude is not None:
        exclude = np.asarray(exclude, dtype=np.int64).reshape(num_query)
    if k <= 0 or num_ref == 0:
        empty = np.zeros((batch, num_query, max(k, 0)))
        return Neighbors(empty.astype(np.int64), empty + np.inf, empty.astype(bool))
    if batch * num_query * num_ref <= DENSE_LIMIT:
        index, distance = _dense(query, reference, k, exclude)
    else:
        index, distance = _kdtree(query, reference, k, radius, exclude)
    valid = distance <= radius
    index = np.where(valid, index, 0)
    distance = np.where(valid, distance, np.inf)
    return Neighbors(index, distance, valid)


TIE_M = 1e-9  # distances this close order as equal: by index


def tie_key(distance: np.ndarray) -> np.ndarray:
    """The key neighbours are ordered by (then by index): the distance (m) rounded to steps of TIE_M (rounded,
    not floored: formations put neighbours at round distances like 1.2 m, on a step's edge). Robots docked on
    a regular formation stand at exactly equal distances from a neighbour; the per-robot form, whose positions
    differ from the batched form's by rounding (1e-16 m), had ordered such a tie by that rounding and chosen
    another third-nearest graph neighbour (a 14-robot ring, 1 mm apart after 1.5 s)."""
    return np.round(distance / TIE_M)


def planar_distance(offset: np.ndarray) -> np.ndarray:
    """|offset| over the last axis (length 2), m: sqrt(x^2 + y^2), bit for bit np.linalg.norm(offset, axis=-1)
    (numpy sums the two squares in that order) at a fraction of its cost on the small arrays of one robot."""
    x, y = offset[..., 0], offset[..., 1]
    return np.sqrt(x * x + y * y)


def _dense(query, reference, k, exclude):
    distance = planar_distance(query[:, :, None, :] - reference[:, None, :, :])  # B x Q x R
    batch, num_query, num_ref = distance.shape
    if exclude is not None:
        distance[:, np.arange(num_query), exclude] = np.inf
    flat = distance.reshape(batch * num_query, num_ref)  # one row per (b, q): a gather of plain fancy indexing
    order = np.argsort(tie_key(flat), axis=-1, kind="stable")[:, :k]  # stable: ties broken by index
    nearest = flat[np.arange(batch * num_query)[:, None], order]
    shape = (batch, num_query, order.shape[-1])
    return _pad(order.reshape(shape), nearest.reshape(shape), k)


def _kdtree(query, reference, k, radius, exclude):
    from scipy.spatial import cKDTree

    batch, num_query, _ = query.shape
    num_ref = reference.shape[1]
    extra = 0 if exclude is None else 1
    wanted = min(k + extra, num_ref)
    indices = np.zeros((batch, num_query, wanted), dtype=np.int64)
    distances = np.full((batch, num_query, wanted), np.inf)
    upper = radius * (1 + 1e-12) if np.isfinite(radius) else np.inf
    for b in range(batch):
        d, i = cKDTree(reference[b]).query(query[b], k=wanted, distance_upper_bound=upper)
        indices[b] = np.asarray(i).reshape(num_query, wanted)
        distances[b] = np.asarray(d).reshape(num_query, wanted)
    # Recompute distances exactly as the dense path does, so both paths agree bit for bit.
    missing = indices >= num_ref
    indices = np.where(missing, 0, indices)
    exact = planar_distance(query[:, :, None, :] - gather_rows(reference, indices))
    distances = np.where(missing, np.inf, exact)
    if exclude is not None:
        distances = np.where(indices == exclude[None, :, None], np.inf, distances)
    order = np.lexsort((indices, tie_key(distances)), axis=-1)[..., :k]
    return _pad(np.take_along_axis(indices, order, -1), np.take_along_axis(distances, order, -1), k)


def _pad(index: np.ndarray, distance: np.ndarray, k: int):
    missing = k - index.shape[-1]
    if missing > 0:
        pad = [(0, 0)] * (index.ndim - 1) + [(0, missing)]
        index = np.pad(index, pad)
        distance = np.pad(distance, pad, constant_values=np.inf)
    return index.astype(np.int64), distance


def gather_rows(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """values[b, index[b, q, j]] for every b, q, j: [B, R, F] and [B, Q, k] -> [B, Q, k, F]."""
    batch = values.shape[0]
    return values[np.arange(batch)[:, None, None], index]
