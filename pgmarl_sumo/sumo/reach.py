"""Which tasks of an episode any execution could reach: a property of the network under the true closures.

A task is *reachable* when, under some closure state in force between its release and the horizon
(the runtime and static schedules as they hold, not what the platform or one strategy's vehicles saw),
a route on the turn graph leads onto its edge from one of the episode's depots (a depot a closure holds
when the fleet enters is none: its vehicle never starts). Every strategy of an
episode is scored against the same set: a reachable task still open at the end is a failure, whether
the fleet was lost, stalled or out of time. ``docs/metrics.md`` states the scoring rule.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.sparse import csr_matrix, vstack
from scipy.sparse.csgraph import breadth_first_order

from pgmarl_sumo.core.closures import ClosureSchedule
from pgmarl_sumo.sumo.adapter import SumoNetwork


def reachable_from(network: SumoNetwork, closed: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """``(arcs,)`` whether each arc can be driven onto from one of the ``sources`` arcs while the arcs of
    ``closed`` are closed (a vehicle on a closed source arc may leave it; the sources count as reached)."""
    n = network.topology.n_arcs
    graph = network.successors.multiply((~closed)[None, :]).tocsr()
    graph.eliminate_zeros()  # csgraph reads a stored zero as an arc
    start = csr_matrix((np.ones(len(sources), dtype=np.int8), (np.zeros(len(sources), dtype=np.int64),
                                                               np.asarray(sources, dtype=np.int64))),
                       shape=(1, n))
    with_root = vstack([graph, start]).tocsr()
    with_root.resize((n + 1, n + 1))
    order = breadth_first_order(with_root, n, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, dtype=bool)
    reached[order] = True
    return reached[:n]


def closure_states(network: SumoNetwork, schedule: ClosureSchedule, begin_s: float,
                   end_s: float) -> Iterator[tuple[float, float, np.ndarray]]:
    """Each closure state of ``schedule`` in force in ``[begin_s, end_s)``: ``(from, until, closed arcs)``."""
    resolved = schedule.resolve(network)
    changes = schedule.change_times()
    starts = np.unique(np.concatenate([[begin_s], changes[(changes > begin_s) & (changes < end_s)]]))
    for begin, until in zip(starts.tolist(), [*starts[1:].tolist(), end_s], strict=True):
        yield begin, until, resolved.closed_mask(begin)


def reachable_tasks(network: SumoNetwork, schedule: ClosureSchedule, depots: np.ndarray,
                    task_arcs: np.ndarray, release_at: np.ndarray, begin_s: float,
                    end_s: float) -> np.ndarray:
    """``(tasks,)`` whether each task is reachable (see the module docstring): ``schedule`` holds every
    true closure, ``depots`` the depot arcs (the fleet enters at ``begin_s``), ``release_at`` each task's
    release in SUMO time (a task released at or after ``end_s`` is reachable under no state)."""
    depots = np.asarray(depots, dtype=np.int64)
    sources = depots[~schedule.resolve(network).closed_mask(begin_s)[depots]]
    release_at = np.asarray(release_at, dtype=np.float64)
    task_arcs = np.asarray(task_arcs, dtype=np.int64)
    out = np.zeros(task_arcs.size, dtype=bool)
    first = float(release_at.min()) if release_at.size else end_s
    for _, until, closed in closure_states(network, schedule, first, end_s):
        live = (release_at < until) & (release_at < end_s) & ~out  # the state holds in these windows
        if live.any():
            out[live] = reachable_from(network, closed, sources)[task_arcs[live]]
    return out
