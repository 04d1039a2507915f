"""The SUMO → Topology adapter: nodes, arcs, compass sectors, turns, cfg parsing, errors."""

from __future__ import annotations

import shutil
import subprocess
import time

import networkx as nx
import numpy as np
import pytest
import sumolib
from scenario_factory import SPECS, build_net, plain_net

from pgmarl_sumo import sumo_nets
from pgmarl_sumo.core.closures import ClosureSchedule, parse_close_option
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.observation import encode, signs
from pgmarl_sumo.core.potentials import Potentials
from pgmarl_sumo.core.topology import DOWN, LEFT, RIGHT, UP
from pgmarl_sumo.sumo.adapter import (
    COMPASS,
    FLEET_VCLASS,
    assign_directions,
    config_files,
    load_network,
)
from pgmarl_sumo.sumo.rerouters import sumocfg_closures
from pgmarl_sumo.sumo.tasks import read_tasks, sample_points


@pytest.fixture(scope="module")
def district10():
    return load_network(sumo_nets.scenario_path("district10"))


@pytest.fixture(scope="module")
def irregular():
    return load_network(sumo_nets.scenario_path("irregular"))


def _arc(topo, node, direction):
    a = topo.dir_arc[topo.node_index(node), direction]
    return topo.arc_ids[a] if a >= 0 else None


def test_district10_nodes_arcs_and_compass(district10):
    topo = district10.topology
    assert topo.n_nodes == 100 and topo.n_arcs == 360
    assert not any(a.startswith(":") for a in topo.arc_ids)
    np.testing.assert_array_equal(topo.xy % 100, 0)
    assert [_arc(topo, "E5", d) for d in (UP, DOWN, LEFT, RIGHT)] == ["E5E6", "E5E4", "E5D5", "E5F5"]
    assert [_arc(topo, "A0", d) for d in (UP, DOWN, LEFT, RIGHT)] == ["A0A1", None, None, "A0B0"]
    assert (topo.dir_arc >= 0).sum() == topo.n_arcs
    sumo_net = sumolib.net.readNet(str(district10.net_file))
    length = np.array([sumo_net.getEdge(a).getLength() for a in topo.arc_ids])
    np.testing.assert_allclose(topo.arc_length, length)
    assert district10.lanes["E5E6"] == ("E5E6_0", "E5E6_1")


def test_district10_signs_are_exact(district10):
    topo = district10.topology
    assert 0 < topo.sign_tol < 50
    rng = np.random.default_rng(0)
    nodes, targets = rng.integers(0, topo.n_nodes, size=(2, 200))
    col = np.array([ord(n[0]) - ord("A") for n in topo.node_ids])
    row = np.array([int(n[1]) for n in topo.node_ids])
    expected = np.column_stack([np.sign(col[targets] - col[nodes]),
                                np.sign(row[targets] - row[nodes])])
    np.testing.assert_array_equal(signs(topo, nodes, targets), expected)


def test_observation_on_district10_sees_closures():
    cfg = sumo_nets.scenario_path("district10")
    net = load_network(cfg)
    topo = net.topology
    c4, target = topo.node_index("C4"), topo.node_index("J9")
    nodes, targets = np.array([c4]), np.array([target])
    dist = Potentials(topo, targets).field
    open_state = encode(topo, nodes, targets, dist)
    assert open_state.tolist() == [((1 + 1) * 3 + (1 + 1)) * 16]  # NE of C4, nothing blocked
    sumocfg_closures(cfg).apply(net, 0.0)
    dist = Potentials(topo, targets).field
    state = encode(topo, nodes, targets, dist)
    assert state[0] % 16 == 1 << UP  # C5 is a wall junction: north is closed
    assert state[0] // 16 == open_state[0] // 16
    hop = encode(topo, nodes, targets, dist, state_kind="next-hop-sign")
    assert hop[0] // 16 == (1 + 1) * 3 + (0 + 1)  # steps east to D4, around the wall


def test_clash_rule_matches_docstring():
    # One node at the origin, arcs at the given angles (degrees) to distinct nodes.
    def assign(angles):
        rad = np.radians(angles)
        xy = np.vstack([[0, 0], np.column_stack([np.cos(rad), np.sin(rad)]) * 100])
        k = len(angles)
        ids = tuple(f"e{i}" for i in range(k))
        return assign_directions(xy, np.zeros(k, dtype=np.int64), np.arange(1, k + 1), ids)[0]

    assert assign([0, 90, 180, 270]).tolist() == [1, 3, 2, 0]
    # 70° and 100° both prefer north: 70°→E (70°) + 100°→N (10°) beats 20° + 80°.
    assert assign([70, 100]).tolist() == [1, -1, -1, 0]
    # A lone diagonal ties N and E: the lower direction index (N) wins.
    assert assign([45]).tolist() == [0, -1, -1, -1]
    # Five arcs: the surplus one (nearest to an already matched direction) gets none.
    assert assign([0, 10, 90, 180, 270]).tolist() == [2, 4, 3, 0]
    # Only arcs less than 90° away, so S stays empty; the 90° total ties, the bias picks N+W.
    assert assign([85, 95]).tolist() == [0, -1, 1, -1]


def test_irregular_sectors_at_most_one_arc_per_direction(irregular):
    topo = irregular.topology
    assigned = topo.dir_arc[topo.dir_arc >= 0]
    assert assigned.size == np.unique(assigned).size
    node, direction = np.nonzero(topo.dir_arc >= 0)
    arcs = topo.dir_arc[node, direction]
    assert np.all(topo.arc_src[arcs] == node)
    vec = topo.xy[topo.arc_dst[arcs]] - topo.xy[topo.arc_src[arcs]]
    angle = np.arctan2(vec[:, 1], vec[:, 0])
    dev = np.abs((angle - COMPASS[direction] + np.pi) % (2 * np.pi) - np.pi)
    assert dev.max() < np.pi / 2
    # Every node gets as many directions as it has outgoing arcs, up to four.
    out_degree = np.bincount(topo.arc_src, minlength=topo.n_nodes)
    n_assigned = (topo.dir_arc >= 0).sum(axis=1)
    assert np.all(n_assigned <= np.minimum(out_degree, 4))
    assert (n_assigned == np.minimum(out_degree, 4)).mean() > 0.9
    assert topo.sign_tol > 0


def test_irregular_vclass_filter_and_lanes(irregular):
    net = sumolib.net.readNet(str(irregular.net_file))
    for e in net.getEdges():
        usable = tuple(lane.getID() for lane in e.getLanes() if lane.allows(FLEET_VCLASS))
        assert irregular.lanes.get(e.getID(), ()) == usable
    sidewalks = [lane.getID() for e in net.getEdges() for lane in e.getLanes()
                 if not lane.allows(FLEET_VCLASS)]
    assert sidewalks and set(sidewalks) <= irregular.ignored_ids
    assert irregular.lane_arc[irregular.lanes[irregular.topology.arc_ids[3]][0]][0] == 3
    walkers = load_network(irregular.net_file, vclass="pedestrian")
    assert walkers.topology.n_arcs == sum(
        any(lane.allows("pedestrian") for lane in e.getLanes()) for e in net.getEdges()
    )
    with pytest.raises(InputError, match="vclass.*hovercraft"):
        load_network(irregular.net_file, vclass="hovercraft")


def test_irregular_turn_connections_honoured(irregular):
    topo = irregular.topology
    net = sumolib.net.readNet(str(irregular.net_file))
    for a, edge_id in enumerate(topo.arc_ids):
        allowed = {e.getID() for e in net.getEdge(edge_id).getAllowedOutgoing(FLEET_VCLASS)}
        assert {topo.arc_ids[b] for b in irregular.next_arcs(a)} == allowed
    nxt = irregular.successors.tocoo()
    assert np.all(topo.arc_dst[nxt.row] == topo.arc_src[nxt.col])
    cand = topo.dir_arc[topo.arc_dst]
    assert np.all(irregular.turn_ok <= (cand >= 0))
    # Some existing compass move is not connected from the incoming edge (e.g. no U-turn).
    assert ((cand >= 0) & ~irregular.turn_ok).any()
    a = int(np.flatnonzero(irregular.turn_ok.any(axis=1))[0])
    for d in np.flatnonzero(irregular.turn_ok[a]):
        assert cand[a, d] in irregular.next_arcs(a)


@pytest.mark.parametrize("name", sumo_nets.BUNDLED)
@pytest.mark.parametrize("weight", ["hops", "length"])
def test_potentials_equal_networkx_shortest_paths(name, weight):
    net = load_network(sumo_nets.scenario_path(name))
    topo = net.topology
    g = nx.MultiDiGraph()
    sumo_net = sumolib.net.readNet(str(net.net_file))
    for e in sumo_net.getEdges():
        if e.allows(FLEET_VCLASS):
            g.add_edge(e.getFromNode().getID(), e.getToNode().getID(),
                       w=1.0 if weight == "hops" else e.getLength())
    targets = np.arange(0, topo.n_nodes, 7)
    field = Potentials(topo, targets, weight=weight).field
    reverse = g.reverse()
    for k, t in enumerate(targets):
        ref = nx.single_source_dijkstra_path_length(reverse, topo.node_ids[t], weight="w")
        want = np.array([ref.get(v, np.inf) for v in topo.node_ids])
        np.testing.assert_allclose(field[k], want)


def test_length_potentials_equal_sumolib_routes_on_district10(district10):
    topo = district10.topology
    sumo_net = sumolib.net.readNet(str(district10.net_file))
    field = Potentials(topo, np.arange(topo.n_nodes), weight="length").field
    rng = np.random.default_rng(3)
    for a, b in rng.integers(0, topo.n_arcs, size=(25, 2)):
        if a == b:
            continue
        _, cost = sumo_net.getShortestPath(sumo_net.getEdge(topo.arc_ids[a]),
                                           sumo_net.getEdge(topo.arc_ids[b]), vClass=FLEET_VCLASS)
        between = field[topo.arc_src[b], topo.arc_dst[a]]
        assert cost == pytest.approx(topo.arc_length[a] + between + topo.arc_length[b])


def test_sumocfg_parsing_ignores_gui_only_and_splits_lists(tmp_path):
    net = sumo_nets.scenario_path("district10").parent / "district10.net.xml"
    cfg = tmp_path / "sub" / "x.sumocfg"
    cfg.parent.mkdir()
    cfg.write_text(
        "<configuration>\n"
        f'  <input><net-file value="{net}"/><route-files value="a.rou.xml, b.rou.xml"/></input>\n'
        '  <gui_only><net-file value="missing.net.xml"/></gui_only>\n'
        "</configuration>\n"
    )
    assert config_files(cfg, "route-files") == [cfg.parent / "a.rou.xml", cfg.parent / "b.rou.xml"]
    assert config_files(cfg, "net-file") == [net]
    assert config_files(cfg, "additional-files") == []
    assert load_network(cfg).topology.n_nodes == 100


def test_bad_inputs_raise_input_error_naming_the_file(tmp_path):
    broken = tmp_path / "broken.net.xml"
    broken.write_text("<net><edge id='a'")
    with pytest.raises(InputError, match="broken.net.xml"):
        load_network(broken)
    with pytest.raises(InputError, match="absent.net.xml"):
        load_network(tmp_path / "absent.net.xml")
    no_net = tmp_path / "no_net.sumocfg"
    no_net.write_text('<configuration><input><route-files value="r.xml"/></input></configuration>')
    with pytest.raises(InputError, match="no_net.sumocfg.*net-file"):
        load_network(no_net)
    dangling = tmp_path / "dangling.sumocfg"
    dangling.write_text('<configuration><input><net-file value="gone.net.xml"/></input>'
                        "</configuration>")
    with pytest.raises(InputError, match="gone.net.xml"):
        load_network(dangling)
    bad_cfg = tmp_path / "bad.sumocfg"
    bad_cfg.write_text("<configuration><input>")
    with pytest.raises(InputError, match="bad.sumocfg"):
        load_network(bad_cfg)
    with pytest.raises(InputError, match="missing.sumocfg"):
        load_network(tmp_path / "missing.sumocfg")
    not_a_net = tmp_path / "routes.net.xml"
    not_a_net.write_text("<routes/>")
    with pytest.raises(InputError, match="routes.net.xml.*no edges"):
        load_network(not_a_net)


@pytest.mark.slow
def test_large_random_network_loads_in_seconds(tmp_path):
    import sumo

    out = tmp_path / "big.net.xml"
    subprocess.run([f"{sumo.SUMO_HOME}/bin/netgenerate", "--rand", "--rand.iterations", "2000",
                    "--seed", "1", "-L", "2", "--random-lanenumber", "--bidi-probability", "0.8",
                    "--tls.guess", "--no-warnings", "-o", str(out)],
                   check=True, capture_output=True, timeout=300)
    start = time.perf_counter()
    net = load_network(out)
    elapsed = time.perf_counter() - start
    print(f"loaded {net.topology.n_nodes} junctions / {net.topology.n_arcs} edges in {elapsed:.2f} s")
    assert net.topology.n_nodes >= 1900
    assert elapsed < 10
    assigned = net.topology.dir_arc[net.topology.dir_arc >= 0]
    assert assigned.size == np.unique(assigned).size


LINE = {n: (100.0 * i, 0.0) for i, n in enumerate("ABCDE")}


def test_few_usable_edges_are_explained_edge_count_vclass_and_strong_part(tmp_path):
    # A one-way street: every edge is its own strongly connected part.
    net = load_network(plain_net(tmp_path / "oneway.net.xml", LINE,
                                 [(f"{a}{b}", a, b, "") for a, b in zip("ABCD", "BCDE", strict=True)]))
    with pytest.raises(InputError) as err:
        sample_points(net, 3, np.random.default_rng(0))
    message = str(err.value)
    assert "only 1 usable edges for 3 points" in message
    assert ("of its 4 edges, 4 allow vClass 'delivery', 1 of those lie in the largest strongly "
            "connected part") in message
    assert "no other road vClass may use more edges" in message and "\n" not in message


def test_a_vclass_with_more_edges_is_suggested(tmp_path):
    two_way = [(f"{a}{b}", a, b, allow) for a, b in zip("ABCD", "BCDE", strict=True)
               for allow in ("passenger",)]
    two_way += [(f"{b}{a}", b, a, "passenger") for a, b in zip("ABCD", "BCDE", strict=True)]
    path = plain_net(tmp_path / "cars.net.xml", LINE, two_way)
    with pytest.raises(InputError, match=r"cars.net.xml: none of its 8 edges allows vClass 'delivery'; "
                                         r"vClass 'passenger' may use 8: choose the fleet's class with "
                                         r"--vclass passenger"):
        load_network(path)
    mixed = [(e, a, b, "" if e in ("AB", "BA") else allow) for e, a, b, allow in two_way]
    net = load_network(plain_net(tmp_path / "mixed.net.xml", LINE, mixed))
    with pytest.raises(InputError, match=r"of its 8 edges, 2 allow vClass 'delivery', 1 of those .*"
                                         r"vClass 'passenger' may use 8: .*--vclass passenger"):
        sample_points(net, 3, np.random.default_rng(0))
    assert len(sample_points(load_network(path, vclass="passenger"), 3, np.random.default_rng(0))) == 3


def test_openstreetmap_ids_work_for_tasks_closures_and_depots(tmp_path):
    path = tmp_path / "osm.net.xml"
    build_net(SPECS["osm"], path)
    net = load_network(path)
    edge, back = "-219816216#0", "--219816216#0"
    assert {edge, back, "-219816216#1", "-4712#0"} <= set(net.lanes)
    assert "--4712#0" not in net.lanes  # the one-way way has no reverse edge
    tasks = tmp_path / "tasks.csv"
    tasks.write_text(f"task_id,edge,pos,service_s\nt0,{edge},10,30\nt1,{back},20.5,0\n")
    assert [(t.edge, t.task_id) for t in read_tasks(tasks, net)] == [(edge, "t0"), (back, "t1")]
    schedule = ClosureSchedule((parse_close_option(f"{edge}@30.5:900"),
                                parse_close_option(f"{net.lanes[back][0]}@0:")))
    closed = schedule.validate(net).closed_mask(net, 31)
    assert sorted(net.topology.arc_ids[a] for a in np.flatnonzero(closed)) == sorted([edge, back])
    points = sample_points(net, 2, np.random.default_rng(1), exclude={edge})
    assert all(e in net.lanes and e != edge for e, _ in points)


def test_a_network_read_once_is_handed_out_as_copies_and_read_again_once_its_file_changes(tmp_path):
    """An episode closes arcs on its network: no copy may see another's closures, and a changed net
    file is read anew."""
    net = tmp_path / "n.net.xml"
    shutil.copy(sumo_nets.scenario_dir("district10") / "district10.net.xml", net)
    first = load_network(net)
    first.topology.close([0])
    again = load_network(net)
    assert again.topology.n_arcs == 360 and not again.topology.closed.any()
    assert again.topology is not first.topology
    shutil.copy(sumo_nets.scenario_dir("irregular") / "irregular.net.xml", net)
    assert load_network(net).topology.n_arcs != 360
