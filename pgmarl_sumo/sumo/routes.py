"""Shortest routes on a SUMO network's turn graph, following live closures.

Routes are searched on the *line graph*: nodes are the fleet's arcs (SUMO edges),
arcs the connections its vClass may take. A closed edge cannot be entered; a
vehicle already on it may leave. A step costs the length of the edge entered
(``length``), 1 (``hops``) or its travel time (``traveltime``, see
:mod:`pgmarl_sumo.sumo.traveltimes`). Dispatch costs, routes and the next-hop
potential all come from one cached single-target field per target
(:meth:`TurnRouter.costs_to`); a closure change drops only the fields it can alter.

A field is searched on the *class graph*, the turn graph with the arcs that have
the same successors merged (their costs to any target but themselves are equal):
a class per junction where every turn is allowed, so about a third of the turn
graph's size on a city, with the same sums in the same order as a search on the
turn graph (:mod:`pgmarl_sumo.sumo.field_kernel`).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix, diags

from pgmarl_sumo.sumo import field_kernel
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.field_kernel import TurnClasses

_TOL = 1e-9
#: what a step on the turn graph costs: the edge's length, 1, or its travel time
WEIGHTS: tuple[str, ...] = ("length", "hops", "traveltime")


class TurnRouter:
    """Closure-aware shortest paths over the turn graph of ``network``."""

    def __init__(self, network: SumoNetwork, weight: str = "length") -> None:
        if weight not in WEIGHTS:
            raise ValueError(f"weight must be one of {', '.join(WEIGHTS)}, not {weight!r}")
        self.network = network
        self.weight = weight
        topo = network.topology
        if weight == "hops":
            self.step_cost = np.ones(topo.n_arcs)
        elif weight == "length":
            self.step_cost = topo.arc_length.copy()
        elif network.speed_limit is None:
            raise ValueError("weight 'traveltime' needs the network's speed limits")
        else:
            self.step_cost = topo.arc_length / network.speed_limit
        self._preds = network.successors.T.tocsr()
        self._classes = TurnClasses(network.successors)
        field_kernel.load()
        self._version = -1
        self._closed = np.zeros(topo.n_arcs, dtype=bool)
        self._graph: csr_matrix | None = None
        self._entry_cost = self.step_cost
        """What entering each arc costs now: its step cost, inf while it is closed."""
        self._fields = np.empty((topo.n_arcs, 0))  # columns [0, self._n): the cached fields
        self._n = 0
        self._col = np.full(topo.n_arcs, -1, dtype=np.int64)
        """Each arc's column in ``_fields`` as a target, -1 while its field is not cached."""
        self._csr_lists: tuple | None = None
        self._hops: dict[int, dict[int, int]] = {}
        """Per target, the successor each arc's route to it takes (dropped with the fields)."""
        self.solves = 0
        """Single-target shortest-path solves so far (a cache miss each)."""

    def graph(self) -> csr_matrix:
        """``G[a, b]`` = cost of entering open arc b through a connection from arc a."""
        topo = self.network.topology
        if self._graph is None or self._version != topo.version:
            changed = np.flatnonzero(topo.closed != self._closed)
            open_ = diags(np.where(topo.closed, 0.0, self.step_cost))
            self._graph = (self.network.successors @ open_).tocsr()
            self._graph.eliminate_zeros()
            self._entry_cost = np.where(topo.closed, np.inf, self.step_cost)
            self._keep([t for t in np.flatnonzero(self._col >= 0)
                        if not self._alters(self._fields[:, self._col[t]], changed, topo.closed)])
            self._closed = topo.closed.copy()
            self._version = topo.version
        return self._graph

    def _alters(self, field: np.ndarray, changed: np.ndarray, closed: np.ndarray) -> bool:
        """Whether flipping the arcs ``changed`` (now ``closed[changed]``) can change ``field``."""
        for b in changed:
            preds = self._preds.indices[self._preds.indptr[b]:self._preds.indptr[b + 1]]
            via_b = self.step_cost[b] + field[b]
            if not np.isfinite(via_b):
                continue  # b cannot reach the target: no path to it runs through b
            tol = _TOL * max(1.0, via_b)
            if closed[b] and np.any(np.abs(field[preds] - via_b) <= tol):
                return True  # b was on a shortest path
            if not closed[b] and np.any(field[preds] > via_b + tol):
                return True  # b opens a shorter path
        return False

    def set_step_cost(self, cost: np.ndarray) -> None:
        """New ``(arcs,)`` step costs (live travel times); every cached field is dropped."""
        if self.weight == "hops":
            raise ValueError("a 'hops' router has no step costs to set")
        self.step_cost = np.asarray(cost, dtype=np.float64).copy()
        self._graph = None
        self._keep([])

    def costs_to(self, target: int) -> np.ndarray:
        """``(arcs,)`` cost from being on each arc to being on ``target`` (0 on it; cached)."""
        self.graph()
        if self._col[target] < 0:
            self._solve(np.array([target]))
        return self._fields[:, self._col[target]]

    def _solve(self, targets: np.ndarray) -> None:
        """Solve the fields of ``targets`` (distinct, not cached yet) in one call and cache them."""
        self.solves += len(targets)
        n, k = self._n, len(targets)
        if n + k > self._fields.shape[1]:  # grow by doubling; earlier columns are copied, not changed
            grown = np.empty((self._fields.shape[0], max(2 * self._fields.shape[1], n + k, 16)))
            grown[:, :n] = self._fields[:, :n]
            self._fields = grown
        field_kernel.solve_fields(self._classes, self._entry_cost, targets, self._fields, n)
        self._col[targets] = np.arange(n, n + k)
        self._n = n + k

    def _keep(self, targets: list[int] | np.ndarray) -> None:
        """Drop every cached field but those of ``targets``, into a new array (a field handed out
        earlier never changes)."""
        targets = np.asarray(targets, dtype=np.int64)
        self._fields = self._fields[:, self._col[targets]]
        self._col[:] = -1
        self._col[targets] = np.arange(len(targets))
        self._n = len(targets)
        self._hops = {}

    def cost_matrix(self, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """``(len(sources), len(targets))`` route costs from each source arc to each target arc."""
        self.graph()
        targets = np.asarray(targets, dtype=np.int64)
        cols = self._col[targets]
        if (cols < 0).any():
            self._solve(np.unique(targets[cols < 0]))
            cols = self._col[targets]
        return field_kernel.gather(self._fields, np.ascontiguousarray(sources, dtype=np.int64), cols)

    def point_costs(self, source_arcs: np.ndarray, source_pos: np.ndarray, target_arcs: np.ndarray,
                    target_pos: np.ndarray) -> np.ndarray:
        """``(sources, targets)`` costs from points to points, each ``pos`` metres along its arc: the rest
        of the source arc, the field from its end, and the target arc up to the point (a share of an
        arc's step cost as of its length). A point behind another on the same arc is reached by
        leaving the arc and coming back to it.
        """
        topo = self.network.topology
        src, tgt = np.asarray(source_arcs, dtype=np.int64), np.asarray(target_arcs, dtype=np.int64)
        source_pos, target_pos = np.asarray(source_pos, dtype=float), np.asarray(target_pos, dtype=float)
        length = np.maximum(topo.arc_length, 1e-9)
        rest = (1.0 - source_pos / length[src]) * self.step_cost[src]
        short = (1.0 - target_pos / length[tgt]) * self.step_cost[tgt]
        fields = self.cost_matrix(src, tgt)
        out = rest[:, None] + fields - short[None, :]
        same = src[:, None] == tgt[None, :]
        if same.any():
            g = self.graph()
            for i, j in zip(*np.nonzero(same), strict=True):
                if target_pos[j] >= source_pos[i]:
                    out[i, j] = (target_pos[j] - source_pos[i]) / length[src[i]] * self.step_cost[src[i]]
                    continue
                a = src[i]
                succ, cost = g.indices[g.indptr[a]:g.indptr[a + 1]], g.data[g.indptr[a]:g.indptr[a + 1]]
                back = (cost + self.costs_to(int(a))[succ]).min() if succ.size else np.inf
                out[i, j] = rest[i] + back - short[j]
        return out

    def _lists(self) -> tuple[list[int], list[int], list[float]]:
        """The graph's CSR arrays as Python lists (route walks step through them one arc at a time)."""
        g = self.graph()
        if self._csr_lists is None or self._csr_lists[0] is not g:
            self._csr_lists = (g, g.indptr.tolist(), g.indices.tolist(), g.data.tolist())
        return self._csr_lists[1:]

    @staticmethod
    def _next(a: int, field: np.ndarray, csr: tuple[list[int], list[int], list[float]]) -> tuple[int, float]:
        """The successor of arc a that is cheapest to the target (the first of equals), and its cost."""
        indptr, indices, data = csr
        best, best_cost = -1, np.inf
        for i in range(indptr[a], indptr[a + 1]):
            cost = data[i] + field[indices[i]]
            if cost < best_cost or best < 0:
                best, best_cost = indices[i], cost
        return best, best_cost

    def route(self, source: int, target: int, *, leave_first: bool = False) -> list[int] | None:
        """Arcs from ``source`` to ``target`` inclusive, or None if unreachable.

        With ``leave_first`` the route must leave ``source`` before reaching
        ``target`` even when they are equal (a loop back to a point behind).
        """
        field = self.costs_to(target)
        csr = self._lists()
        path = [source]
        if leave_first:
            nxt, cost = self._next(source, field, csr)
            if not np.isfinite(cost):
                return None
            path.append(nxt)
        elif not np.isfinite(field[source]):
            return None
        hops = self._hops.setdefault(target, {})  # the steps earlier routes to this target took
        while path[-1] != target:
            a = path[-1]
            nxt = hops.get(a)
            if nxt is None:
                nxt = hops[a] = self._next(a, field, csr)[0]
            path.append(nxt)
        return path
