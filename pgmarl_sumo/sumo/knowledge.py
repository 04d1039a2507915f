"""What the platform knows of the closures, apart from what holds (``--closure-info``).

SUMO's permissions and the mask of :attr:`ClosureKnowledge.truth` follow the real
schedule; the run's own network, which dispatch, the planners and the broadcast
potential read, holds what the platform *knows*: ``global`` (every change at once),
``delayed:S`` (starts and ends S seconds late) or ``local[:S]`` (a start once a
fleet vehicle is heading into the junction before the closed edge — it enters an
edge ending there, or is on one when the closure starts — broadcast S seconds
later; an end S seconds after it). Closures in force at the start are always known,
and a vehicle always sees the exits of the junction it is heading into as they are.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from pgmarl_sumo.sumo.adapter import SumoNetwork

MODES: tuple[str, ...] = ("global", "delayed", "local")


@dataclass(frozen=True)
class ClosureInfo:
    """A ``--closure-info`` setting: its mode and broadcast delay (s)."""

    mode: str = "global"
    delay_s: float = 0.0

    @classmethod
    def parse(cls, text: str) -> ClosureInfo:
        """``global``, ``delayed:SECONDS`` or ``local[:SECONDS]``; ``ValueError`` says what is wrong."""
        mode, sep, delay = str(text).partition(":")
        try:
            delay_s = float(delay) if sep else 0.0
        except ValueError:
            delay_s = math.nan
        if mode not in MODES or (mode == "global" and sep) or (mode == "delayed" and not sep) \
                or not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"must be global, delayed:SECONDS or local[:SECONDS] with SECONDS ≥ 0, "
                             f"got {text!r}")
        return cls(mode, delay_s)


#: every change known at once
GLOBAL = ClosureInfo()


class ClosureKnowledge:
    """The platform's closure mask (``network.topology``) against the true one (``truth.topology``)."""

    def __init__(self, info: ClosureInfo, network: SumoNetwork) -> None:
        self.info = info
        self.network = network
        topo = network.topology
        self.truth = network if info.mode == "global" else \
            replace(network, topology=replace(topo, closed=topo.closed.copy(), version=0))
        """The network whose mask follows the schedule (the platform's own under ``global``)."""
        self._events: list[tuple[float, int, int, bool]] = []
        """Heap of (time known, order, arc, closed) the platform learns."""
        self._order = itertools.count()
        self._reported = np.zeros(topo.n_arcs, dtype=bool)
        """Closed arcs a fleet vehicle reported that the platform does not know yet."""
        self._exits = np.argsort(topo.arc_src, kind="stable")
        """Arcs by the junction they leave: junction u's are ``_exits[_exit_at[u]:_exit_at[u + 1]]``."""
        self._exit_at = np.searchsorted(topo.arc_src[self._exits], np.arange(topo.n_nodes + 1))

    @property
    def exact(self) -> bool:
        """Whether the platform knows every change at once."""
        return self.truth is self.network

    def start(self) -> None:
        """The closures in force at the start are known."""
        self.network.topology.set_closed(self.truth.topology.closed)

    def _learn(self, t: float, arc: int, closed: bool) -> None:
        heapq.heappush(self._events, (t + self.info.delay_s, next(self._order), arc, closed))

    def changed(self, t: float, arcs: np.ndarray) -> None:
        """The true state of ``arcs`` changed at t."""
        if self.exact:
            return
        closed = self.truth.topology.closed
        for a in arcs.tolist():
            if self.info.mode == "delayed" or not closed[a]:
                self._learn(t, a, bool(closed[a]))

    def sighted(self, t: float, arcs: np.ndarray) -> None:
        """Fleet vehicles are on ``arcs`` at t (they entered them, or a closure just started): under
        ``local`` they report the closed exits of the junctions ahead that the platform does not know of."""
        if self.info.mode != "local" or not arcs.size:
            return
        closed, known = self.truth.topology.closed, self.network.topology.closed
        for u in np.unique(self.network.topology.arc_dst[arcs]).tolist():
            for e in self._exits[self._exit_at[u]:self._exit_at[u + 1]].tolist():
                if closed[e] and not known[e] and not self._reported[e]:
                    self._reported[e] = True
                    self._learn(t, e, True)

    def next_change(self) -> float:
        """When the platform learns something next (inf if nothing is on its way)."""
        return self._events[0][0] if self._events else math.inf

    def update(self, t: float) -> bool:
        """Apply what the platform learns by t; returns whether its mask changed."""
        if self.next_change() > t:
            return False
        mask = self.network.topology.closed.copy()
        while self._events and self._events[0][0] <= t:
            _, _, a, closed = heapq.heappop(self._events)
            mask[a] = closed
            if closed:
                self._reported[a] = False
        return self.network.topology.set_closed(mask).size > 0
