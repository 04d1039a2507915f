"""Closure-aware distance fields to task nodes (the PG-MARL potentials Φ).

:class:`Potentials` keeps one row per target node and follows the topology's
closure mask: after a closure change it recomputes only the rows the change can
affect. Closing arc u→v of cost w changes a field d only if the arc lay on a
shortest path (``d[u] == w + d[v]``); reopening it only if it now offers a
shortcut (``d[u] > w + d[v]``). Unreachable is ``inf``.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.allocation.routing import distances_to
from pgmarl_sumo.core.topology import Topology


class Potentials:
    """Distance fields ``field[k, node]`` from every node to ``targets[k]``.

    Args:
        topology: the network; its closure mask is read on every access.
        targets: target node indices (duplicates allowed).
        weight: ``"hops"`` (BFS) or ``"length"`` (Dijkstra on arc lengths).
    """

    def __init__(self, topology: Topology, targets: np.ndarray, weight: str = "hops") -> None:
        self.topology = topology
        self.targets = np.asarray(targets, dtype=np.int64)
        self.weight = weight
        self._closed = topology.closed.copy()
        self._version = topology.version
        self._field = self._compute(np.arange(self.targets.size))
        self.recomputed_rows = 0

    def _compute(self, rows: np.ndarray) -> np.ndarray:
        graph = self.topology.graph(self.weight)
        return distances_to(graph, self.targets[rows], unweighted=self.weight == "hops")

    def _arc_cost(self, arcs: np.ndarray) -> np.ndarray:
        if self.weight == "hops":
            return np.ones(arcs.size)
        return self.topology.arc_length[arcs]

    @property
    def field(self) -> np.ndarray:
        """``(targets, nodes)`` distances under the topology's current closures."""
        topo = self.topology
        if topo.version != self._version:
            changed = np.flatnonzero(topo.closed != self._closed)
            if changed.size:
                u, v = topo.arc_src[changed], topo.arc_dst[changed]
                w = self._arc_cost(changed)
                du, dv = self._field[:, u], self._field[:, v]
                now_closed = topo.closed[changed]
                on_path = np.isfinite(du) & np.isclose(du, w + dv)
                shortcut = du > w + dv + 1e-9
                hit = np.where(now_closed, on_path, shortcut).any(axis=1)
                rows = np.flatnonzero(hit)
                if rows.size:
                    self._field[rows] = self._compute(rows)
                    self.recomputed_rows += rows.size
            self._closed = topo.closed.copy()
            self._version = topo.version
        return self._field

    def __getitem__(self, k: int) -> np.ndarray:
        return self.field[k]
