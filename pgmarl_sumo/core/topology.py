"""The one discrete abstraction shared by the grid world and SUMO networks.

A :class:`Topology` is a directed graph of nodes with planar coordinates (y up,
"north") whose arcs carry an id (a SUMO edge id where there is one) and a length.
Each node has at most one outgoing arc per compass direction, and the direction
index is the PG-MARL action index: 0 up (north), 1 down (south), 2 left (west),
3 right (east), 4 stay. Closures are a boolean mask over arcs that may change at
run time; every change bumps :attr:`Topology.version`, so caches know when to
refresh. Arcs without a compass direction still count for shortest paths.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

ACTIONS: tuple[str, ...] = ("up", "down", "left", "right", "stay")
UP, DOWN, LEFT, RIGHT, STAY = range(5)
N_ACTIONS = 5
DIRECTION_VECTORS = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]], dtype=np.int64)


@dataclass(eq=False)
class Topology:
    """Directed graph with compass-direction arcs and a mutable closure mask.

    Attributes:
        node_ids: one name per node (a SUMO junction id, or ``"r,c"`` on a grid).
        xy: ``(n, 2)`` planar coordinates, y pointing north.
        arc_src, arc_dst: ``(m,)`` node indices of each arc's ends.
        arc_ids: one name per arc (a SUMO edge id, or ``"r,c>r,c"`` on a grid).
        arc_length: ``(m,)`` arc lengths (metres in SUMO, 1 on a grid).
        dir_arc: ``(n, 4)`` arc index leaving each node northwards, southwards,
            westwards and eastwards, or -1 where there is none.
        closed: ``(m,)`` closure mask; change it only through :meth:`close`,
            :meth:`reopen` or :meth:`set_closed`.
        sign_tol: coordinate differences within ``±sign_tol`` count as 0 in
            the PG-MARL direction signs (0 on a grid; the SUMO adapter sets a
            fraction of the typical edge length).
    """

    node_ids: tuple[str, ...]
    xy: np.ndarray
    arc_src: np.ndarray
    arc_dst: np.ndarray
    arc_ids: tuple[str, ...]
    arc_length: np.ndarray
    dir_arc: np.ndarray
    closed: np.ndarray = field(default=None)  # type: ignore[assignment]
    sign_tol: float = 0.0
    version: int = 0

    def __post_init__(self) -> None:
        m = len(self.arc_ids)
        self.xy = np.asarray(self.xy, dtype=np.float64).reshape(-1, 2)
        self.arc_src = np.asarray(self.arc_src, dtype=np.int64)
        self.arc_dst = np.asarray(self.arc_dst, dtype=np.int64)
        self.arc_length = np.asarray(self.arc_length, dtype=np.float64)
        self.dir_arc = np.asarray(self.dir_arc, dtype=np.int64).reshape(-1, 4)
        if self.closed is None:
            self.closed = np.zeros(m, dtype=bool)
        n = len(self.node_ids)
        if not (len(self.xy) == len(self.dir_arc) == n):
            raise ValueError("node_ids, xy and dir_arc must have one row per node")
        if not (len(self.arc_src) == len(self.arc_dst) == len(self.arc_length) == m):
            raise ValueError("arc arrays must have one entry per arc")
        self._arc_index = {a: i for i, a in enumerate(self.arc_ids)}
        self._node_index = {v: i for i, v in enumerate(self.node_ids)}
        self._cache: dict[str, tuple[int, object]] = {}

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_arcs(self) -> int:
        return len(self.arc_ids)

    def arc_index(self, arc_id: str) -> int:
        """Index of the arc named ``arc_id``; ``KeyError`` names it if unknown."""
        try:
            return self._arc_index[arc_id]
        except KeyError:
            raise KeyError(f"unknown edge {arc_id!r}") from None

    def find_arc(self, arc_id: str) -> int:
        """Index of the arc named ``arc_id``, or -1 if there is none (e.g. an internal edge)."""
        return self._arc_index.get(arc_id, -1)

    def node_index(self, node_id: str) -> int:
        """Index of the node named ``node_id``; ``KeyError`` names it if unknown."""
        try:
            return self._node_index[node_id]
        except KeyError:
            raise KeyError(f"unknown node {node_id!r}") from None

    # --- closures -----------------------------------------------------------------
    def set_closed(self, mask: np.ndarray) -> np.ndarray:
        """Replace the closure mask; returns the indices of arcs whose state changed."""
        mask = np.asarray(mask, dtype=bool)
        changed = np.flatnonzero(mask != self.closed)
        if changed.size:
            self.closed = mask.copy()
            self.version += 1
        return changed

    def close(self, arcs: Iterable[int]) -> np.ndarray:
        """Close the given arc indices; returns those that were open."""
        mask = self.closed.copy()
        mask[list(arcs)] = True
        return self.set_closed(mask)

    def reopen(self, arcs: Iterable[int]) -> np.ndarray:
        """Reopen the given arc indices; returns those that were closed."""
        mask = self.closed.copy()
        mask[list(arcs)] = False
        return self.set_closed(mask)

    # --- derived tables (cached per closure version) ------------------------------
    def _cached(self, key: str, build):
        hit = self._cache.get(key)
        if hit is None or hit[0] != self.version:
            hit = (self.version, build())
            self._cache[key] = hit
        return hit[1]

    def move_table(self) -> np.ndarray:
        """``(n, 5)`` node reached by each action, -1 where the move is blocked.

        Blocked means no arc in that direction, or a closed one; ``stay`` maps a
        node to itself.
        """

        def build() -> np.ndarray:
            table = np.full((self.n_nodes, N_ACTIONS), -1, dtype=np.int64)
            has = self.dir_arc >= 0
            arc = np.where(has, self.dir_arc, 0)
            ok = has & ~self.closed[arc]
            table[:, :4] = np.where(ok, self.arc_dst[arc], -1)
            table[:, STAY] = np.arange(self.n_nodes)
            return table

        return self._cached("moves", build)

    def closed_arcs(self) -> frozenset[int]:
        """The closed arcs as a set: a membership test for one arc at a time, without numpy."""
        return self._cached("closed-set", lambda: frozenset(np.flatnonzero(self.closed).tolist()))

    def blocked_bits(self) -> np.ndarray:
        """``(n,)`` 4-bit static O_local: bit d set where direction d is blocked."""

        def build() -> np.ndarray:
            blocked = self.move_table()[:, :4] < 0
            return (blocked * (1 << np.arange(4))).sum(axis=1).astype(np.int64)

        return self._cached("bits", build)

    def graph(self, weight: str = "hops") -> csr_matrix:
        """Open arcs as a CSR matrix ``G[u, v]`` (the cheapest of parallel arcs).

        ``weight`` is ``"hops"`` (every arc 1) or ``"length"``.
        """
        if weight not in ("hops", "length"):
            raise ValueError(f"weight must be 'hops' or 'length', not {weight!r}")

        def build() -> csr_matrix:
            from scipy.sparse import csr_matrix  # scipy loads on first use, not with the package

            open_ = ~self.closed
            src, dst = self.arc_src[open_], self.arc_dst[open_]
            w = np.ones(src.size) if weight == "hops" else self.arc_length[open_]
            order = np.lexsort((w, dst, src))
            src, dst, w = src[order], dst[order], w[order]
            first = np.ones(src.size, dtype=bool)
            first[1:] = (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])
            n = self.n_nodes
            return csr_matrix((w[first], (src[first], dst[first])), shape=(n, n))

        return self._cached(f"graph-{weight}", build)

    def largest_component(self) -> np.ndarray:
        """Nodes of the largest strongly connected part under the current closures."""
        from scipy.sparse.csgraph import connected_components

        _, label = connected_components(self.graph(), directed=True, connection="strong")
        return np.flatnonzero(label == np.bincount(label).argmax())
