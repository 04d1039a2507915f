"""BFS routes on a SUMO network's turn graph, following live closures.

Vehicles move from edge to edge through connections, so routes are searched
on the *line graph*: nodes are the fleet's arcs (SUMO edges), arcs the
connections allowed for its vClass (:attr:`SumoNetwork.successors`). A closed
edge cannot be entered; a vehicle already on it may leave. A step costs the
length of the edge entered (``weight="length"``, the default: on a road
network the paper's BFS routing becomes shortest-distance routing) or 1
(``weight="hops"``, BFS proper).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix, diags
from scipy.sparse.csgraph import shortest_path

from pgmarl_sumo.sumo.adapter import SumoNetwork


class TurnRouter:
    """Closure-aware BFS over the turn graph of ``network`` (cached per closure version)."""

    def __init__(self, network: SumoNetwork, weight: str = "length") -> None:
        if weight not in ("length", "hops"):
            raise ValueError(f"weight must be 'length' or 'hops', not {weight!r}")
        self.network = network
        self.weight = weight
        self._version = -1
        self._graph: csr_matrix | None = None
        self._to: dict[int, np.ndarray] = {}

    def graph(self) -> csr_matrix:
        """``G[a, b]`` = cost of entering open arc b through a connection from arc a."""
        topo = self.network.topology
        if self._graph is None or self._version != topo.version:
            cost = topo.arc_length if self.weight == "length" else np.ones(topo.n_arcs)
            open_ = diags(np.where(topo.closed, 0.0, cost))
            self._graph = (self.network.successors @ open_).tocsr()
            self._graph.eliminate_zeros()
            self._version = topo.version
            self._to = {}
        return self._graph

    def hops(self, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(dist, predecessors)`` from each source arc: shape ``(k, arcs)``."""
        sources = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        d, p = shortest_path(self.graph(), directed=True, unweighted=self.weight == "hops", indices=sources,
                             return_predecessors=True)
        return np.atleast_2d(d), np.atleast_2d(p)

    def costs_to(self, target: int) -> np.ndarray:
        """``(arcs,)`` cost from being on each arc to being on ``target`` (0 on it; cached)."""
        graph = self.graph()
        if target not in self._to:
            d = shortest_path(graph.T.tocsr(), directed=True, unweighted=self.weight == "hops",
                              indices=[target])
            self._to[target] = d[0]
        return self._to[target]

    def route(self, source: int, target: int, *, leave_first: bool = False) -> list[int] | None:
        """Arcs from ``source`` to ``target`` inclusive, or None if unreachable.

        With ``leave_first`` the route must leave ``source`` before reaching
        ``target`` even when they are equal (a loop back to a point behind).
        """
        if leave_first:
            g = self.graph()
            nxt = g.indices[g.indptr[source] : g.indptr[source + 1]]
            if nxt.size == 0:
                return None
            d, p = self.hops(nxt)
            best = int(np.argmin(d[:, target]))
            if not np.isfinite(d[best, target]):
                return None
            return [source, *_walk(p[best], int(nxt[best]), target)]
        d, p = self.hops(np.array([source]))
        if not np.isfinite(d[0, target]):
            return None
        return _walk(p[0], source, target)


def _walk(pred: np.ndarray, source: int, target: int) -> list[int]:
    path = [target]
    while path[-1] != source:
        path.append(int(pred[path[-1]]))
    return path[::-1]
