"""The turn-graph router: fields, routes and what a closure change keeps cached."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from scenario_factory import GRID, SPECS, Spec, build_net
from scipy.sparse.csgraph import shortest_path

from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.field_kernel import TurnClasses
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo_nets import scenario_path


@pytest.fixture(scope="module")
def irregular():
    return load_network(scenario_path("irregular"))


def line_graph(net) -> nx.DiGraph:
    topo = net.topology
    g = nx.DiGraph()
    g.add_nodes_from(range(topo.n_arcs))
    s = net.successors.tocoo()
    for a, b in zip(s.row, s.col, strict=True):
        if not topo.closed[b]:
            g.add_edge(int(a), int(b), weight=float(topo.arc_length[b]))
    return g


def test_fields_and_routes_match_networkx_through_closure_changes(irregular):
    topo = irregular.topology
    router = TurnRouter(irregular)
    rng = np.random.default_rng(0)
    targets = rng.choice(topo.n_arcs, 8, replace=False)
    kept = 0
    for _ in range(12):
        topo.set_closed(rng.random(topo.n_arcs) < 0.05)
        g = line_graph(irregular)
        before = router.solves
        for t in targets:
            field = router.costs_to(int(t))
            want = nx.single_source_dijkstra_path_length(g.reverse(), int(t))
            expect = np.array([want.get(a, np.inf) for a in range(topo.n_arcs)])
            np.testing.assert_allclose(field, expect, rtol=1e-9)
            a = int(rng.integers(topo.n_arcs))
            route = router.route(a, int(t))
            if np.isfinite(expect[a]):
                assert route[0] == a and route[-1] == t
                assert all(g.has_edge(x, y) for x, y in zip(route, route[1:], strict=False))
                assert sum(topo.arc_length[route[1:]]) == pytest.approx(expect[a])
            else:
                assert route is None
        kept += len(targets) - (router.solves - before)
    topo.set_closed(np.zeros(topo.n_arcs, dtype=bool))
    assert kept > 0  # some fields survived a closure change they could not affect


NETS = {"spider": SPECS["spider"].net, "oneway": SPECS["random-oneway"].net, "osm": SPECS["osm"].net,
        "no-uturn": (*GRID, "--no-turnarounds")}


@pytest.mark.parametrize("net_args", list(NETS.values()), ids=list(NETS))
def test_fields_equal_a_search_on_the_turn_graph_itself_to_the_last_bit(net_args, tmp_path):
    """The class graph merges arcs with the same successors; its fields must be the turn graph's exactly,
    under closures and each weight, also where an arc is entered from several classes (no U-turns)."""
    path = tmp_path / "net.net.xml"
    build_net(Spec(net_args), path)
    net = load_network(path)
    topo, rng = net.topology, np.random.default_rng(3)
    classes = TurnClasses(net.successors)
    if "--no-turnarounds" in net_args:
        assert np.diff(classes.label_ptr).max() > 1  # some arc is entered from two classes
    else:
        assert classes.n < topo.n_arcs  # arcs into a junction with every turn allowed are one class
    for share in (0.0, 0.1):
        topo.set_closed(rng.random(topo.n_arcs) < share)
        for weight in ("length", "hops", "traveltime"):
            router = TurnRouter(net, weight)
            targets = rng.choice(topo.n_arcs, min(40, topo.n_arcs), replace=False)
            want = shortest_path(router.graph().T.tocsr(), directed=True, unweighted=weight == "hops",
                                 indices=targets).T
            np.testing.assert_array_equal(router.cost_matrix(np.arange(topo.n_arcs), targets), want)
    router = TurnRouter(net, "length")  # steps from 1 mm to 1 km: buckets wider than the cheapest step
    router.set_step_cost(10.0 ** rng.uniform(-3, 3, topo.n_arcs))
    want = shortest_path(router.graph().T.tocsr(), directed=True, indices=targets).T
    np.testing.assert_array_equal(router.cost_matrix(np.arange(topo.n_arcs), targets), want)


def test_a_closure_off_every_shortest_path_keeps_the_field(irregular):
    topo = irregular.topology
    topo.set_closed(np.zeros(topo.n_arcs, dtype=bool))
    router = TurnRouter(irregular)
    field = router.costs_to(0)
    used = {b for a in range(topo.n_arcs) if np.isfinite(field[a]) and a != 0
            for b in [router.route(a, 0)[1]]}
    spare = next(b for b in range(topo.n_arcs) if b not in used and b != 0)
    topo.close([spare])
    router.costs_to(0)
    assert router.solves == 1
    topo.close([router.route(int(np.argmax(np.where(np.isfinite(field), field, -1))), 0)[1]])
    router.costs_to(0)
    assert router.solves == 2
    topo.set_closed(np.zeros(topo.n_arcs, dtype=bool))


def test_leave_first_loops_back_to_the_same_edge(irregular):
    topo = irregular.topology
    topo.set_closed(np.zeros(topo.n_arcs, dtype=bool))
    router = TurnRouter(irregular)
    a = int(np.flatnonzero(np.isfinite(router.costs_to(5)))[0])
    loop = router.route(5, 5, leave_first=True)
    assert loop[0] == 5 and loop[-1] == 5 and len(loop) > 2
    assert router.route(a, a) == [a]


def test_cost_matrix_solves_each_missing_target_once_and_matches_the_fields(irregular):
    topo = irregular.topology
    rng = np.random.default_rng(1)
    topo.set_closed(rng.random(topo.n_arcs) < 0.05)
    router = TurnRouter(irregular)
    sources, targets = rng.choice(topo.n_arcs, 6, replace=False), rng.choice(topo.n_arcs, 5, replace=False)
    router.costs_to(int(targets[0]))
    cost = router.cost_matrix(sources, np.r_[targets, targets[:2]])  # repeated targets: solved once
    assert router.solves == len(targets)
    fresh = TurnRouter(irregular)
    for j, t in enumerate(np.r_[targets, targets[:2]]):
        np.testing.assert_array_equal(cost[:, j], fresh.costs_to(int(t))[sources])
    assert router.cost_matrix(sources, targets[:0]).shape == (6, 0)
    more = rng.choice(topo.n_arcs, 40, replace=False)
    wide = router.cost_matrix(sources, more)  # the field store grows past its first rows
    for j, t in enumerate(more):
        np.testing.assert_array_equal(wide[:, j], fresh.costs_to(int(t))[sources])
    handed_out = router.costs_to(int(targets[0]))  # column 0 of the store
    held = handed_out.copy()
    topo.close([int(targets[0])])  # drops column 0's field and keeps some others
    before = router.solves
    router.cost_matrix(sources, more)
    assert router.solves - before < len(more)  # some fields survive the closure
    kept = router.solves
    router.costs_to(int(targets[0]))
    assert int(targets[0]) not in more and router.solves == kept + 1  # column 0's field was dropped
    np.testing.assert_array_equal(handed_out, held)  # a field handed out earlier never changes
    topo.set_closed(np.zeros(topo.n_arcs, dtype=bool))


def test_point_costs_are_the_driven_lengths_between_points_on_a_lattice():
    """100 m blocks: from 30 m along 0,0>0,1 to 20 m along 0,1>0,2 is 70 + 20 m; to a point behind on the
    same edge the way leaves the edge and comes back (U-turns at both junctions: 70 + 100 + 10)."""
    from fake_sim import lattice_network

    net = lattice_network(["...."])
    topo, router = net.topology, TurnRouter(net)
    a, b = topo.arc_index("0,0>0,1"), topo.arc_index("0,1>0,2")
    costs = router.point_costs([a, a], [30.0, 30.0], [b, a, a], [20.0, 80.0, 10.0])
    assert costs.tolist()[0] == pytest.approx([90.0, 50.0, 70.0 + 100.0 + 10.0])
    assert costs[1] == pytest.approx(costs[0])
    traveltime = TurnRouter(net, "traveltime")  # 10 m/s everywhere: a tenth of the lengths
    assert traveltime.point_costs([a], [30.0], [b], [20.0])[0, 0] == pytest.approx(9.0)
