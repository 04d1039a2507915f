"""Closures: rerouter/CSV/object readers, --close, validation, masks over time."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from pgmarl_sumo import sumo_nets
from pgmarl_sumo.core.closures import Closure, ClosureSchedule, ScheduleCursor, parse_close_option, read_csv
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.potentials import Potentials
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap
from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.rerouters import load_closures, read_rerouters, sumocfg_closures

REROUTERS = """<additional>
  <rerouter id="a" edges="A0A1">
    <interval begin="10" end="20">
      <closingReroute id="E4F4" allow="authority"/>
      <destProbReroute id="J9J8"/>
    </interval>
    <interval begin="30">
      <closingLaneReroute id="D5D6_0"/>
      <closingLaneReroute id="D5D6_1" disallow="passenger"/>
    </interval>
  </rerouter>
  <rerouter id="b" edges="B0B1">
    <interval end="5"><closingReroute id="F4E4"/></interval>
  </rerouter>
  <busStop id="ignored" lane="A0A1_0" startPos="1" endPos="9"/>
</additional>
"""


@pytest.fixture
def district10():
    return load_network(sumo_nets.scenario_path("district10"))


def _ids(net, mask):
    return sorted(net.topology.arc_ids[i] for i in np.flatnonzero(mask))


def test_read_rerouters_intervals_and_defaults(tmp_path):
    path = tmp_path / "rr.xml"
    path.write_text(REROUTERS)
    got = [(c.target, c.begin_s, c.end_s) for c in read_rerouters(path)]
    assert got == [("E4F4", 10, 20), ("D5D6_0", 30, math.inf), ("D5D6_1", 30, math.inf),
                   ("F4E4", 0, 5)]
    assert {c.source for c in read_rerouters(path)} == {str(path)}
    assert len(load_closures(path)) == 4


def test_read_csv_schedule(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("target,begin_s,end_s\nE4F4,300,1500\n\nD5D6_0, 60 ,\n")
    assert [(c.target, c.begin_s, c.end_s) for c in read_csv(path)] == [
        ("E4F4", 300, 1500), ("D5D6_0", 60, math.inf)]
    assert len(load_closures(path)) == 2


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("edge,begin,end\nE4F4,1,2\n", "c.csv: header"),
        ("target,begin_s,end_s\nE4F4,soon,2\n", "c.csv: line 2: begin_s: not a number"),
        ("target,begin_s,end_s\nE4F4,1\n", "c.csv: line 2: expected 3 fields"),
        ("target,begin_s,end_s\nE4F4,5,2\n", "c.csv: closure of 'E4F4': end_s"),
        ("", "c.csv: header"),
    ],
)
def test_read_csv_rejects_bad_rows(tmp_path, text, match):
    path = tmp_path / "c.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_csv(path)


def test_bad_closure_files(tmp_path):
    with pytest.raises(InputError, match="nope.csv: closures file not found"):
        load_closures(tmp_path / "nope.csv")
    with pytest.raises(InputError, match="nope.xml: closures file not found"):
        load_closures(tmp_path / "nope.xml")
    (tmp_path / "c.json").write_text("{}")
    with pytest.raises(InputError, match="c.json: closures must be"):
        load_closures(tmp_path / "c.json")
    (tmp_path / "bad.xml").write_text("<additional><rerouter>")
    with pytest.raises(InputError, match="bad.xml: malformed XML"):
        load_closures(tmp_path / "bad.xml")
    (tmp_path / "t.xml").write_text('<additional><rerouter id="r"><interval begin="x">'
                                    '<closingReroute id="E"/></interval></rerouter></additional>')
    with pytest.raises(InputError, match="t.xml: rerouter 'r': interval begin: not a time"):
        load_closures(tmp_path / "t.xml")


def test_a_network_given_as_closures_is_refused_by_its_root_element():
    from pgmarl_sumo.sumo_nets import scenario_path

    net = scenario_path().with_suffix("").with_suffix(".net.xml")
    with pytest.raises(InputError, match=r"not a rerouter file \(root element <net>, expected <additional"):
        load_closures(net)


@pytest.mark.parametrize("suffix", [".xml", ".csv"])
def test_unknown_edge_or_lane_names_file_and_id(tmp_path, district10, suffix):
    for bad in ("Z9Z8", "E4F4_7"):
        path = tmp_path / f"closures{suffix}"
        if suffix == ".csv":
            path.write_text(f"target,begin_s,end_s\n{bad},0,10\n")
        else:
            path.write_text(f'<additional><rerouter id="r" edges="A0A1"><interval begin="0">'
                            f'<closingReroute id="{bad}"/></interval></rerouter></additional>')
        schedule = load_closures(path)
        with pytest.raises(InputError, match=rf"closures\{suffix}: unknown edge or lane '{bad}'"):
            schedule.validate(district10)
        with pytest.raises(InputError, match=bad):
            schedule.apply(district10, 0.0)


def test_parse_close_option():
    assert parse_close_option("E4F4@300:900") == Closure("E4F4", 300, 900, "--close")
    assert parse_close_option("E4F4_1@5:").end_s == math.inf
    assert parse_close_option("E4F4@:60").begin_s == 0
    for bad in ("E4F4", "E4F4@300", "@1:2", "E4F4@a:b", "E4F4@9:3"):
        with pytest.raises(InputError, match="--close"):
            parse_close_option(bad)


def test_from_objects_accepts_closures_tuples_and_mappings():
    schedule = ClosureSchedule.from_objects(
        [Closure("A", 1, 2), ("B", 3, 4), ("C",), {"target": "D", "begin_s": 5}]
    )
    assert [(c.target, c.begin_s, c.end_s) for c in schedule] == [
        ("A", 1, 2), ("B", 3, 4), ("C", 0, math.inf), ("D", 5, math.inf)]
    with pytest.raises(InputError, match=r"python\[0\]: expected"):
        ClosureSchedule.from_objects([{"target": "A", "when": 3}])
    with pytest.raises(InputError, match=r"python\[1\]: begin_s: not a number"):
        ClosureSchedule.from_objects([("A", 1, 2), ("B", "x", 4)])
    assert schedule.records()[1] == {"target": "B", "begin_s": 3.0, "end_s": 4.0,
                                     "source": "python[1]", "allow": "", "disallow": ""}


def test_lane_closures_close_an_edge_only_when_all_fleet_lanes_are_closed(district10, tmp_path):
    path = tmp_path / "closures.csv"
    path.write_text("target,begin_s,end_s\nE4F4,300,1500\nF4E4,300,1500\nD5D6_0,600,900\nD5D6_1,600,1200\n")
    schedule = load_closures(path)
    assert schedule.change_times().tolist() == [300, 600, 900, 1200, 1500]
    assert _ids(district10, schedule.closed_mask(district10, 0)) == []
    assert _ids(district10, schedule.closed_mask(district10, 300)) == ["E4F4", "F4E4"]
    assert _ids(district10, schedule.closed_mask(district10, 600)) == ["D5D6", "E4F4", "F4E4"]
    # From 900 s only lane D5D6_1 is closed: the edge stays open on lane 0.
    assert _ids(district10, schedule.closed_mask(district10, 900)) == ["E4F4", "F4E4"]
    assert _ids(district10, schedule.closed_mask(district10, 1500)) == []
    twice = ClosureSchedule.from_objects([("D5D6_0", 0, 9), ("D5D6_0", 0, 9)])
    assert _ids(district10, twice.closed_mask(district10, 1)) == []


@pytest.mark.parametrize("seed", range(4))
def test_a_cursor_follows_the_schedule_exactly(district10, seed):
    """Edge and lane closures overlapping, touching and repeating: at every change time (and between) the
    cursor's mask and the targets it closed are those the schedule holds then."""
    rng = np.random.default_rng(seed)
    lanes = [lane for edge_lanes in district10.lanes.values() for lane in edge_lanes]
    ids = [str(t) for t in rng.choice(list(district10.lanes) + lanes, size=12)]
    closures = []
    for _ in range(200):
        begin = float(rng.integers(0, 50))
        closures.append(Closure(ids[rng.integers(len(ids))], begin, begin + float(rng.integers(1, 20))))
    schedule = ClosureSchedule(tuple(closures))
    cursor = ScheduleCursor(schedule.resolve(district10))
    closed: set[str] = set()
    for t in sorted({*schedule.change_times().tolist(), 0.5, 25.5, 99.0}):
        now, opened = cursor.advance(t)
        closed = (closed | set(now)) - set(opened)
        assert closed == {c.target for c in schedule.active(t)}, t
        np.testing.assert_array_equal(cursor.mask, schedule.closed_mask(district10, t))
    with pytest.raises(ValueError, match="only moves forward"):
        cursor.advance(1.0)


def test_lanes_the_fleet_cannot_use_are_valid_and_ignored():
    net = load_network(sumo_nets.scenario_path("irregular"))
    edge = next(e for e, lanes in net.lanes.items() if len(lanes) == 2)
    sidewalk = f"{edge}_0"
    assert sidewalk in net.ignored_ids and sidewalk not in net.lanes[edge]
    one_lane = ClosureSchedule.from_objects([(sidewalk,), (net.lanes[edge][0],)])
    assert not one_lane.closed_mask(net, 0).any()
    both = one_lane + ClosureSchedule.from_objects([(net.lanes[edge][1],)])
    assert _ids(net, both.closed_mask(net, 0)) == [edge]


def test_apply_follows_schedule_and_potentials_follow_topology(district10):
    topo = district10.topology
    schedule = ClosureSchedule.from_objects([("E4F4", 10, 20), ("F4E4", 10, 20)])
    pot = Potentials(topo, np.array([topo.node_index("F4")]), weight="length")
    before = pot.field.copy()
    e4 = topo.node_index("E4")
    assert schedule.apply(district10, 0).size == 0
    assert sorted(topo.arc_ids[a] for a in schedule.apply(district10, 10)) == ["E4F4", "F4E4"]
    assert pot.field[0, e4] > before[0, e4]
    assert schedule.apply(district10, 19.99).size == 0
    assert schedule.apply(district10, 20).size == 2
    np.testing.assert_array_equal(pot.field, before)


def test_static_walls_from_sumocfg(district10):
    schedule = sumocfg_closures(sumo_nets.scenario_path("district10"))
    schedule.apply(district10, 100.0)
    walls = GridMap(PAPER_MAP)
    assert district10.topology.closed.sum() == len(schedule) == 98
    assert (~district10.topology.closed).sum() == walls.topology.n_arcs


def test_grid_arc_ids_work_through_the_same_api():
    grid = GridMap(PAPER_MAP)
    topo = grid.topology
    schedule = ClosureSchedule.from_objects(
        [parse_close_option("0,0>0,1@2:4"), Closure("0,1>0,0", 2, 4)]
    )
    schedule.apply(topo, 3)
    assert sorted(topo.arc_ids[a] for a in np.flatnonzero(topo.closed)) == ["0,0>0,1", "0,1>0,0"]
    assert topo.move_table()[grid.nodes([[0, 0]])[0], 3] == -1
    schedule.apply(topo, 4)
    assert not topo.closed.any()
    with pytest.raises(InputError, match=r"--close: unknown edge or lane '0,0>5,5'"):
        ClosureSchedule((parse_close_option("0,0>5,5@0:1"),)).validate(topo)


def test_closure_rejects_empty_or_reversed_intervals():
    with pytest.raises(InputError, match="x.csv: closure of 'E': end_s"):
        Closure("E", 5, 5, "x.csv")
    with pytest.raises(InputError, match="non-empty"):
        Closure("", 0, 1)


def test_bundled_example_schedules_are_valid():
    for name in sumo_nets.BUNDLED:
        schedule = load_closures(sumo_nets.scenario_dir(name) / "closures.csv")
        net = load_network(sumo_nets.scenario_path(name))
        assert len(schedule.validate(net)) > 0
        assert schedule.closed_mask(net, schedule.change_times()[0]).any()


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@pytest.mark.parametrize(("begin", "end", "expected"), [
    ("0:00:30", "0:15:00", (30, 900)),
    ("1:02:03:04", "", (93784, math.inf)),
    ("30.5", "90.25", (30.5, 90.25)),
    ("7:00:00", "7:30:00.5", (25200, 27000.5)),
])
def test_rerouter_times_in_sumo_formats(tmp_path, begin, end, expected):
    path = _write(tmp_path / "rr.xml", f'<additional><rerouter id="r" edges="A0A1">'
                  f'<interval begin="{begin}" end="{end}"><closingReroute id="E4F4"/></interval>'
                  f'</rerouter></additional>')
    (c,) = read_rerouters(path)
    assert (c.begin_s, c.end_s) == expected


def test_rerouter_definitions_in_a_separate_file(tmp_path):
    # SUMO's "definitions in a separate file" style: the root element's name is arbitrary,
    # the file is relative to the additional file, inline intervals still count.
    _write(tmp_path / "defs" / "close.def.xml",
           '<definitions><interval begin="10" end="0:01:00"><closingReroute id="E4F4"/>'
           '</interval><interval begin="100"><closingLaneReroute id="D5D6_0"/></interval></definitions>')
    path = _write(tmp_path / "add" / "rr.add.xml",
                  '<additional><rerouter id="r" edges="A0A1" file="../defs/close.def.xml"/>'
                  '<rerouter id="s" edges="B0B1" file="../defs/close.def.xml">'
                  '<interval begin="5" end="6"><closingReroute id="F4E4"/></interval></rerouter>'
                  '</additional>')
    got = [(c.target, c.begin_s, c.end_s) for c in read_rerouters(path)]
    assert got == [("E4F4", 10, 60), ("D5D6_0", 100, math.inf),
                   ("F4E4", 5, 6), ("E4F4", 10, 60), ("D5D6_0", 100, math.inf)]
    _write(path, '<additional><rerouter id="r" edges="A0A1" file="gone.xml"/></additional>')
    with pytest.raises(InputError, match=r"rr.add.xml: rerouter 'r': file: .*gone.xml not found"):
        read_rerouters(path)


def test_partial_closures_close_only_for_the_classes_they_close_out(tmp_path, district10):
    assert district10.vclass == "delivery"
    path = _write(tmp_path / "rr.xml", """<additional><rerouter id="r" edges="A0A1">
      <interval begin="0" end="100">
        <closingReroute id="E4F4" allow="authority emergency"/>
        <closingReroute id="F4E4" allow="delivery"/>
        <closingReroute id="A0A1" disallow="delivery passenger"/>
        <closingReroute id="A1A0" disallow="passenger"/>
        <closingReroute id="B0B1" disallow="all"/>
        <closingLaneReroute id="D5D6_0" allow="bus"/>
        <closingLaneReroute id="D5D6_1" allow="bus"/>
        <closingLaneReroute id="D6D5_0" disallow="bus"/>
        <closingLaneReroute id="D6D5_1" disallow="bus"/>
      </interval></rerouter></additional>""")
    schedule = load_closures(path)
    assert schedule.closures[0].allow == frozenset({"authority", "emergency"})
    assert schedule.closures[2].disallow == frozenset({"delivery", "passenger"})
    assert schedule.records()[0]["allow"] == "authority emergency"
    assert _ids(district10, schedule.closed_mask(district10, 50)) == ["A0A1", "B0B1", "D5D6", "E4F4"]
    assert not schedule.closed_mask(district10, 100).any()
    # On a bare topology there is no vClass: every closure closes.
    assert ClosureSchedule.from_objects([Closure("0,0>0,1", allow="delivery")]).closed_mask(
        GridMap(PAPER_MAP).topology, 0).sum() == 1


@pytest.mark.parametrize(("attrs", "match"), [
    ('allow="delivery" disallow="bus"', "give allow or disallow, not both"),
    ('allow="hovercraft"', "closingReroute 'E4F4': allow: unknown vehicle class 'hovercraft'"),
    ('disallow="bus lorry"', "disallow: unknown vehicle class 'lorry'"),
])
def test_partial_closure_errors_name_file_and_attribute(tmp_path, attrs, match):
    path = _write(tmp_path / "rr.xml", f'<additional><rerouter id="r" edges="A0A1"><interval begin="0">'
                  f'<closingReroute id="E4F4" {attrs}/></interval></rerouter></additional>')
    with pytest.raises(InputError, match=match) as err:
        read_rerouters(path)
    assert str(path) in str(err.value)


def test_fractional_closure_times_fire_at_the_first_step_at_or_after_them(district10):
    schedule = ClosureSchedule.from_objects([("E4F4", 30.5, 90.25)])
    assert schedule.change_times().tolist() == [30.5, 90.25]
    for step in (1.0, 0.5, 0.1):
        clock = np.round(np.arange(0, 120, step), 6)
        closed = np.array([schedule.closed_mask(district10, t).any() for t in clock])
        first_on, first_off = clock[closed][0], clock[~closed & (clock > 30.5)][0]
        assert first_on == clock[clock >= 30.5][0]
        assert first_off == clock[clock >= 90.25][0]
        assert len(schedule.active(first_on)) == 1 and not schedule.active(first_off)


def test_osm_style_ids_work_in_close_option_and_schedules():
    c = parse_close_option("-219816216#0@30.5:900")
    assert (c.target, c.begin_s, c.end_s) == ("-219816216#0", 30.5, 900)
    assert parse_close_option("-219816216#0_1@0:").target == "-219816216#0_1"


def test_core_closures_import_nothing_from_the_sumo_side():
    import pgmarl_sumo.core.closures as core

    tree = ast.parse(Path(core.__file__).read_text())
    names = {n.name for node in ast.walk(tree) if isinstance(node, ast.Import) for n in node.names}
    names |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
    assert "pgmarl_sumo.core.topology" in names
    assert not {n for n in names if n.startswith(("pgmarl_sumo.sumo", "sumolib", "libsumo", "traci"))}
    assert "SumoNetwork" not in Path(core.__file__).read_text()
