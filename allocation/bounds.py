"""Lower bounds on what any fleet execution of a scenario costs, collisions ignored.

Every agent that first visits the tasks S walks at least the shortest walk
from its start through S in the best order (Held–Karp over subsets), and the
tasks are split among the agents somehow. So for *any* execution — learned,
planned, colliding or not —

- total moves ≥ min over splits of Σ walk(agent, S_agent) (``sum_bound``), and
- makespan ≥ min over splits of max walk(agent, S_agent) (``makespan_bound``).

A row's ratio to these bounds is an upper bound on its distance from the
optimum. A walk may include a service time at each task and may not start a
service before the task's release (the walk is then a time). Exact and
exponential in the task count (``3^M`` per agent for the split, ``2^M · M²``
for the walks): meant for the paper's 6 tasks, refused past :data:`MAX_TASKS`.
"""

from __future__ import annotations

from functools import cache

import numpy as np

#: largest task count the exact bounds are computed for
MAX_TASKS = 12


def walk_costs(start_dist: np.ndarray, task_dist: np.ndarray, service: np.ndarray | None = None,
               release: np.ndarray | None = None) -> np.ndarray:
    """``(agents, 2**M)`` shortest walk from each agent's start visiting every task of each subset.

    ``start_dist[i, k]`` is the distance from agent i's start to task k,
    ``task_dist[j, k]`` from task j to task k (``inf`` where unreachable);
    ``service[k]`` is added at each task visited, whose service starts no
    earlier than ``release[k]`` (a walk arriving sooner waits). Subset ``s``
    holds task k when bit k of s is set; the empty subset costs 0.

    >>> walk_costs(np.array([[1.0, 3.0]]), np.array([[0.0, 2.0], [2.0, 0.0]])).tolist()
    [[0.0, 1.0, 3.0, 3.0]]
    >>> walk_costs(np.array([[1.0]]), np.zeros((1, 1)), service=np.array([5.0]),
    ...            release=np.array([4.0])).tolist()
    [[0.0, 9.0]]
    """
    n_agents, m = start_dist.shape
    if m > MAX_TASKS:
        raise ValueError(f"exact bounds are computed for at most {MAX_TASKS} tasks, not {m}")
    service = np.zeros(m) if service is None else np.asarray(service, float)
    release = np.zeros(m) if release is None else np.asarray(release, float)
    masks = np.arange(1 << m)
    size = sum((masks >> k) & 1 for k in range(m))
    # ends[i, s, k]: earliest end of a walk of agent i through subset s that ends at task k (k in s);
    # waiting for a release never makes a later task end sooner, so the earliest end is the best one
    ends = np.full((n_agents, masks.size, m), np.inf)
    for k in range(m):
        ends[:, 1 << k, k] = np.maximum(start_dist[:, k], release[k]) + service[k]
    for c in range(2, m + 1):
        layer = masks[size == c]
        for k in range(m):
            s = layer[(layer >> k) & 1 == 1]
            arrive = np.min(ends[:, s ^ (1 << k), :] + task_dist[:, k], axis=2)
            ends[:, s, k] = np.maximum(arrive, release[k]) + service[k]
    walks = ends.min(axis=2)
    walks[:, 0] = 0.0
    return walks


@cache
def _disjoint_pairs(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair (rest, sub) of disjoint subsets of m tasks, sorted by their union, and the
    start of each union's run (for ``reduceat``)."""
    masks = np.arange(1 << m)
    rest, sub = np.nonzero((masks[:, None] & masks[None, :]) == 0)
    order = np.argsort(rest | sub, kind="stable")
    rest, sub = rest[order], sub[order]
    starts = np.flatnonzero(np.r_[True, np.diff(rest | sub) > 0])
    return rest, sub, starts


def split_cost(walks: np.ndarray, combine) -> float:
    """Min over splits of the tasks among the agents of ``combine`` (``np.add``, ``np.maximum``) over the
    agents' ``(agents, 2**M)`` walks."""
    rest, sub, starts = _disjoint_pairs(int(walks.shape[1]).bit_length() - 1)
    best = walks[0]  # best[s]: the agents so far covering exactly s
    for w in walks[1:]:
        best = np.minimum.reduceat(combine(best[rest], w[sub]), starts)
    return float(best[-1])


def fleet_bounds(start_dist: np.ndarray, task_dist: np.ndarray, service: np.ndarray | None = None,
                 release: np.ndarray | None = None) -> tuple[float, float]:
    """``(sum_bound, makespan_bound)`` of a scenario (walks as :func:`walk_costs` takes them): see the
    module docstring.

    >>> d_start = np.array([[1.0, 5.0], [5.0, 1.0]])
    >>> d_task = np.array([[0.0, 4.0], [4.0, 0.0]])
    >>> fleet_bounds(d_start, d_task)  # each agent takes its near task
    (2.0, 1.0)
    """
    walks = walk_costs(np.asarray(start_dist, float), np.asarray(task_dist, float), service, release)
    return split_cost(walks, np.add), split_cost(walks, np.maximum)
