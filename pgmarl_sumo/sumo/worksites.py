"""Works that recur at known sites: ``--worksites K:P:START-END``.

K sites are chosen once per scenario from the network itself: the streets (an edge with its reverse,
if any) whose closure adds the most to the sum of shortest-path lengths between every ordered pair of
junctions of the fleet-usable network, among the streets whose closure leaves every pair connected
(:func:`site_impacts`; the junction graph by edge length, turn restrictions aside). In each episode
each site is closed with probability P from START to END seconds after the begin, drawn by a generator
of the run's seed and the episode's index alone, so every strategy meets the same works.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.tasks import usable_arcs

#: the generator key of the works drawn per episode (test episode e draws from ``(seed, KEY, e)``)
WORKSITES_KEY = 2_000_000


@dataclass(frozen=True)
class Worksites:
    """A ``--worksites`` setting: K sites, each closed per episode with probability ``p`` over
    ``[begin_s, end_s)`` after the scenario's begin."""

    count: int
    p: float
    begin_s: float
    end_s: float

    @classmethod
    def parse(cls, text: str) -> Worksites | None:
        """``none`` (None) or ``K:P:START-END``; ``ValueError`` says what is wrong."""
        if str(text) == "none":
            return None
        try:
            k, p, window = str(text).split(":")
            begin, end = window.split("-")
            out = cls(int(k), float(p), float(begin), float(end))
        except ValueError:
            out = None
        if out is None or out.count < 1 or not 0.0 <= out.p <= 1.0 or not (
                math.isfinite(out.end_s) and 0.0 <= out.begin_s < out.end_s):
            raise ValueError(f"must be none or K:P:START-END with K ≥ 1, 0 ≤ P ≤ 1 and 0 ≤ START < END, "
                             f"got {text!r}")
        return out

    def sites(self, network: SumoNetwork) -> list[tuple[str, ...]]:
        """The K streets of most impact (:func:`site_impacts`), each as its edge ids."""
        impacts = site_impacts(network)
        ranked = sorted(impacts, key=lambda s: (-impacts[s], s))
        return [tuple(network.topology.arc_ids[a] for a in street) for street in ranked[:self.count]]

    def draw(self, sites: list[tuple[str, ...]], seed: int, episode: int,
             begin_s: float) -> tuple[Closure, ...]:
        """The closures of one episode: each site closed with probability ``p`` (SUMO times)."""
        rng = np.random.default_rng([seed, WORKSITES_KEY, episode])
        closed = rng.random(len(sites)) < self.p
        return tuple(Closure(edge, begin_s + self.begin_s, begin_s + self.end_s, source="--worksites")
                     for site, shut in zip(sites, closed, strict=True) if shut for edge in site)


def streets(network: SumoNetwork) -> list[tuple[int, ...]]:
    """The usable network's streets: each arc with its reverse arc (same junctions, swapped), once."""
    topo = network.topology
    arcs = usable_arcs(network).tolist()
    by_ends = {(int(topo.arc_src[a]), int(topo.arc_dst[a])): a for a in arcs}
    out, seen = [], set()
    for a in arcs:
        if a in seen:
            continue
        back = by_ends.get((int(topo.arc_dst[a]), int(topo.arc_src[a])))
        street = (a,) if back is None or back == a else tuple(sorted((a, back)))
        seen.update(street)
        out.append(street)
    return out


def site_impacts(network: SumoNetwork) -> dict[tuple[int, ...], float]:
    """Per street whose closure leaves every junction pair connected: how much its closure adds to the
    sum of shortest-path lengths (m) between every ordered pair of junctions of the usable network."""
    from scipy.sparse import csr_matrix  # here: the CLI's help imports this module
    from scipy.sparse.csgraph import dijkstra

    topo = network.topology
    arcs = usable_arcs(network)
    nodes = np.unique(np.concatenate([topo.arc_src[arcs], topo.arc_dst[arcs]]))
    index = np.full(topo.n_nodes, -1)
    index[nodes] = np.arange(nodes.size)

    def total(kept: np.ndarray) -> float:
        graph = csr_matrix((topo.arc_length[kept], (index[topo.arc_src[kept]], index[topo.arc_dst[kept]])),
                           shape=(nodes.size, nodes.size))
        return float(dijkstra(graph, directed=True).sum())  # inf when a pair is cut

    base = total(arcs)
    impacts = {}
    for street in streets(network):
        cost = total(arcs[~np.isin(arcs, street)])
        if math.isfinite(cost):
            impacts[street] = cost - base
    return impacts
