"""The router's task fields against scipy's Dijkstra on the turn graph, on a generated city.

Builds a seeded ``netgenerate --rand`` network (``--junctions``, default 5,000; the
network of ``bench_scale.py``), closes a share of its edges (``--closed``), and for
``--targets`` random target edges answers a dispatch's cost matrix (200 random
vehicle edges to every target) twice in the same run: with a fresh
:class:`~pgmarl_sumo.sumo.routes.TurnRouter` (its fields on the class graph,
compiled) and with ``scipy.sparse.csgraph.shortest_path`` on the router's own turn
graph, one call for all targets. Prints the graphs' sizes, seconds per field of each
(best of ``--repeats``; the router on one thread and on all of numba's), their ratios, and
whether the whole fields are equal to the last bit, for each step weight.

    python benchmarks/bench_fields.py
    python benchmarks/bench_fields.py --junctions 1500 --targets 400 --closed 0.05
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from bench_scale import build_net
from scipy.sparse.csgraph import shortest_path

from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.field_kernel import TurnClasses
from pgmarl_sumo.sumo.routes import TurnRouter


def best_of(repeats: int, solve, *args) -> float:
    """The fewest seconds of ``repeats`` calls of ``solve(*args)``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        solve(*args)
        times.append(time.perf_counter() - start)
    return min(times)


def router_costs(net, weight: str, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """A fresh router's cost matrix: every target's field solved, then read at the sources."""
    return TurnRouter(net, weight).cost_matrix(sources, targets)


def scipy_costs(graph, weight: str, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The same matrix from scipy's single-target searches on the turn graph (reversed)."""
    return shortest_path(graph, directed=True, unweighted=weight == "hops", indices=targets)[:, sources].T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--junctions", type=int, default=5000)
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--closed", type=float, default=0.0, help="share of edges closed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-fields-") as tmp:
        net = load_network(build_net(Path(tmp) / "city.net.xml", args.junctions, args.seed))
    topo, rng = net.topology, np.random.default_rng(args.seed)
    topo.set_closed(rng.random(topo.n_arcs) < args.closed)
    classes = TurnClasses(net.successors)
    print(f"city: {args.junctions} junctions; turn graph {topo.n_arcs} nodes, {net.successors.nnz} arcs; "
          f"class graph {classes.n} nodes, {classes.into_src.size} arcs; {topo.closed.sum()} edges closed")
    targets = rng.choice(topo.n_arcs, min(args.targets, topo.n_arcs), replace=False)
    sources = rng.choice(topo.n_arcs, min(200, topo.n_arcs), replace=False)  # a dispatch's vehicles
    threads = numba.config.NUMBA_NUM_THREADS
    print(f"ms per field; the router on 1 and on {threads} threads, scipy on one")
    print(f"{'weight':<11} {'router 1':>9} {f'router {threads}':>9} {'scipy':>7} {'scipy ÷ router 1':>16} "
          f"{f'scipy ÷ router {threads}':>16} {'equal':>6}")
    every = np.arange(topo.n_arcs)
    for weight in ("length", "traveltime", "hops"):
        router = TurnRouter(net, weight)  # loads the compiled search before the clock starts
        graph = router.graph().T.tocsr()
        want = scipy_costs(graph, weight, every, targets)
        router_s, equal = {}, True
        for k in (1, threads):
            numba.set_num_threads(k)
            router_s[k] = best_of(args.repeats, router_costs, net, weight, sources, targets)
            equal &= np.array_equal(router_costs(net, weight, every, targets), want)
        scipy_s = best_of(args.repeats, scipy_costs, graph, weight, sources, targets)
        n = len(targets)
        one, all_ = router_s[1], router_s[threads]
        print(f"{weight:<11} {1e3 * one / n:>9.3f} {1e3 * all_ / n:>9.3f} {1e3 * scipy_s / n:>7.3f} "
              f"{scipy_s / one:>16.2f} {scipy_s / all_:>16.2f} {str(equal):>6}")

if __name__ == "__main__":
    main()
