"""Tasks that arrive while the fleet drives: a Poisson process in time over hot spots fixed per scenario.

``--arrivals poisson:RATE_PER_HOUR`` gives each episode's ``--tasks N`` requests release times: the
first N arrivals of a Poisson process of that rate from the episode's begin. ``--hotspots
K[:RADIUS_M]`` places each request on a fleet-usable edge within RADIUS_M of one of K centres, the
centre drawn uniformly per request; the centres are drawn from the scenario itself (a seed hashed from
its network's edge ids), so the pattern recurs from episode to episode and run to run while each
episode's requests differ. Without hot spots requests fall uniformly on the usable edges. Unlike the
tasks drawn at t = 0, two requests may fall on one edge.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.tasks import EDGE_MARGIN_M, Task, usable_arcs

#: radius of a hot spot when ``--hotspots K`` gives none (m)
DEFAULT_RADIUS_M = 300.0


@dataclass(frozen=True)
class Arrivals:
    """An ``--arrivals`` setting: requests per hour of a Poisson process (``none``: every task at t = 0)."""

    rate_per_hour: float

    @classmethod
    def parse(cls, text: str) -> Arrivals | None:
        """``none`` (None) or ``poisson:RATE_PER_HOUR``; ``ValueError`` says what is wrong."""
        if str(text) == "none":
            return None
        kind, _, rate = str(text).partition(":")
        try:
            value = float(rate)
        except ValueError:
            value = math.nan
        if kind != "poisson" or not (math.isfinite(value) and value > 0):
            raise ValueError(f"must be none or poisson:RATE_PER_HOUR with a rate > 0, got {text!r}")
        return cls(value)

    def release_times(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """The first ``count`` arrival times (s after the begin), rounded to 0.1 s."""
        return np.round(np.cumsum(rng.exponential(3600.0 / self.rate_per_hour, size=count)), 1)


@dataclass(frozen=True)
class Hotspots:
    """A ``--hotspots`` setting: K centres and the radius (m) requests fall within."""

    count: int
    radius_m: float = DEFAULT_RADIUS_M

    @classmethod
    def parse(cls, text: str) -> Hotspots | None:
        """``none`` (None), ``K`` or ``K:RADIUS_M``; ``ValueError`` says what is wrong."""
        if str(text) == "none":
            return None
        k, sep, radius = str(text).partition(":")
        try:
            count, radius_m = int(k), float(radius) if sep else DEFAULT_RADIUS_M
        except ValueError:
            count, radius_m = 0, math.nan
        if count < 1 or not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"must be none, K or K:RADIUS_M with K ≥ 1 and RADIUS_M > 0, got {text!r}")
        return cls(count, radius_m)

    def centres(self, network: SumoNetwork) -> np.ndarray:
        """``(K, 2)`` centres: junctions at the start of usable edges, drawn with a seed of the network's
        own edge ids (the same for every episode and run of the scenario)."""
        topo = network.topology
        digest = hashlib.sha256("\n".join(topo.arc_ids).encode()).digest()
        rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
        nodes = np.unique(topo.arc_src[usable_arcs(network)])
        return topo.xy[rng.choice(nodes, size=self.count, replace=self.count > nodes.size)]


def sample_arrivals(network: SumoNetwork, count: int, arrivals: Arrivals, hotspots: Hotspots | None,
                    rng: np.random.Generator, service_s: float) -> list[Task]:
    """``count`` requests (ids ``t0``, ``t1``, …) with release times and places as the module says."""
    topo = network.topology
    release = arrivals.release_times(count, rng)
    pick, frac = draw_places(network, count, hotspots, rng)
    return [Task(f"t{i}", topo.arc_ids[a], round(float(f * topo.arc_length[a]), 2), service_s, float(r))
            for i, (a, f, r) in enumerate(zip(pick.tolist(), frac, release, strict=True))]


def draw_places(network: SumoNetwork, count: int, hotspots: Hotspots | None,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` request places as the module says: their arcs and the fractions of the arcs' lengths."""
    topo = network.topology
    arcs = usable_arcs(network)
    arcs = arcs[topo.arc_length[arcs] > 2 * EDGE_MARGIN_M]
    if hotspots is None:
        pick = rng.choice(arcs, size=count)
    else:
        mid = (topo.xy[topo.arc_src[arcs]] + topo.xy[topo.arc_dst[arcs]]) / 2
        centres = hotspots.centres(network)
        near = [arcs[np.linalg.norm(mid - c, axis=1) <= hotspots.radius_m] for c in centres]
        near = [a if a.size else arcs[[np.argmin(np.linalg.norm(mid - c, axis=1))]]
                for a, c in zip(near, centres, strict=True)]
        spot = rng.integers(0, len(near), size=count)
        pick = np.array([rng.choice(near[s]) for s in spot.tolist()], dtype=np.int64)
    return pick, rng.uniform(0.2, 0.8, size=count)
