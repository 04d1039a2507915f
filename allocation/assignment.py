"""Task allocators: a cost matrix in, one task index (or -1) per agent out.

Every allocator has the signature ``f(cost) -> np.ndarray`` where ``cost`` is an
``(agents, tasks)`` float matrix with ``inf`` for unreachable pairs, and the
result holds, per agent, the index of its task or -1 for none.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment


def hungarian(cost: np.ndarray) -> np.ndarray:
    """Minimum-cost one-to-one assignment; unreachable pairs are never assigned.

    Infinite entries are replaced by a penalty larger than any finite
    assignment can cost, so the solver maximises the number of reachable pairs
    first and minimises their cost second; pairs that still land on a penalty
    are dropped (-1).

    >>> hungarian(np.array([[1.0, 5.0], [2.0, np.inf]])).tolist()
    [1, 0]
    """
    cost = np.asarray(cost, dtype=np.float64)
    n_agents, n_tasks = cost.shape
    out = np.full(n_agents, -1, dtype=np.int64)
    if n_agents == 0 or n_tasks == 0:
        return out
    finite = np.isfinite(cost)
    if finite.all():
        rows, cols = linear_sum_assignment(cost)
        out[rows] = cols
        return out
    if not finite.any():
        return out
    penalty = cost[finite].sum() + 1.0 + abs(cost[finite]).max() * cost.size
    rows, cols = linear_sum_assignment(np.where(finite, cost, penalty))
    keep = finite[rows, cols]
    out[rows[keep]] = cols[keep]
    return out


def greedy_nearest(cost: np.ndarray) -> np.ndarray:
    """Each agent independently takes its cheapest reachable task (ties: lowest index).

    Agents may pick the same task; that is the naive baseline's behaviour.
    """
    cost = np.asarray(cost, dtype=np.float64)
    out = np.full(cost.shape[0], -1, dtype=np.int64)
    if cost.shape[1] == 0:
        return out
    best = np.argmin(cost, axis=1)
    ok = np.isfinite(cost[np.arange(cost.shape[0]), best])
    out[ok] = best[ok]
    return out


ALLOCATORS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "hungarian": hungarian,
    "greedy": greedy_nearest,
}
