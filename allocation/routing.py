"""Shortest-path fields and next hops on CSR graphs (``scipy.sparse.csgraph``)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path


def distances_to(graph: csr_matrix, targets: np.ndarray, *, unweighted: bool = False) -> np.ndarray:
    """Distance from every node *to* each target: shape ``(len(targets), n)``.

    ``graph[u, v]`` is the cost of arc u→v; distances follow arc directions, so
    they are computed on the transposed graph. Unreachable is ``inf``.

    >>> g = csr_matrix(([1.0, 1.0], ([0, 1], [1, 2])), shape=(3, 3))
    >>> distances_to(g, np.array([2])).tolist()
    [[2.0, 1.0, 0.0]]
    """
    targets = np.atleast_1d(np.asarray(targets, dtype=np.int64))
    n = graph.shape[0]
    if targets.size == 0:
        return np.zeros((0, n))
    if targets.min() < 0 or targets.max() >= n:
        raise IndexError(f"target node out of range 0..{n - 1}")
    d = shortest_path(graph.T.tocsr(), directed=True, unweighted=unweighted, indices=targets)
    return np.atleast_2d(d)


def next_hops(dist: np.ndarray, neighbors: np.ndarray, step_cost: np.ndarray | None = None) -> np.ndarray:
    """Per node, the column of ``neighbors`` that descends a distance field fastest.

    Args:
        dist: ``(n,)`` distance of every node to one target.
        neighbors: ``(n, k)`` neighbour node per option, -1 where none.
        step_cost: ``(n, k)`` cost of each option (default 1).

    Returns ``(n,)`` option index with minimal ``step_cost + dist[neighbour]``
    among neighbours strictly closer to the target (ties: lowest index), or -1
    at the target, where the target is unreachable, and where no option descends.
    """
    n, k = neighbors.shape
    cost = np.ones((n, k)) if step_cost is None else step_cost
    nb = np.where(neighbors >= 0, neighbors, 0)
    closer = (neighbors >= 0) & (dist[nb] < dist[:, None])
    via = np.where(closer, cost + dist[nb], np.inf)
    best = np.argmin(via, axis=1)
    return np.where(np.isfinite(via[np.arange(n), best]), best, -1)
