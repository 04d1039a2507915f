"""Bundled scenarios: files, the district10 ↔ PAPER_MAP mapping, the irregular net."""

from __future__ import annotations

import filecmp
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import sumolib

from pgmarl_sumo import sumo_nets
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap
from pgmarl_sumo.sumo.adapter import config_files, load_network
from pgmarl_sumo.sumo.rerouters import sumocfg_closures
from pgmarl_sumo.sumo_nets.generate import junction_of_cell, wall_junctions


def _cell_of_junction(junction: str) -> str:
    """Inverse of the documented mapping: ``C7`` → ``"2,2"``."""
    return f"{9 - int(junction[1])},{'ABCDEFGHIJ'.index(junction[0])}"


@pytest.mark.parametrize("name", sumo_nets.BUNDLED)
def test_scenario_path_resolves_every_bundled_scenario(name):
    cfg = sumo_nets.scenario_path(name)
    assert cfg.is_file() and cfg.suffix == ".sumocfg" and cfg.parent.name == name
    for option in ("net-file", "route-files", "additional-files"):
        files = config_files(cfg, option)
        assert len(files) == 1 and files[0].is_file(), option
        assert not ET.parse(cfg).getroot().find(f"input/{option}").get("value").startswith("/")
    assert (cfg.parent / "closures.csv").is_file()


def test_scenario_path_rejects_unknown_name_listing_valid_ones():
    with pytest.raises(InputError, match="nowhere.*district10, irregular"):
        sumo_nets.scenario_path("nowhere")
    assert sumo_nets.DEFAULT_SCENARIO in sumo_nets.BUNDLED
    assert sumo_nets.scenario_path() == sumo_nets.scenario_path(sumo_nets.DEFAULT_SCENARIO)


def test_cell_junction_mapping_is_documented_one():
    assert junction_of_cell(0, 0) == "A9" and junction_of_cell(9, 9) == "J0"
    assert junction_of_cell(2, 6) == "G7"
    assert wall_junctions()[:3] == ["C8", "C7", "G7"]
    assert len(wall_junctions()) == "".join(PAPER_MAP).count("#")


def test_district10_junctions_edges_and_static_closures():
    cfg = sumo_nets.scenario_path("district10")
    net = sumolib.net.readNet(str(config_files(cfg, "net-file")[0]))
    ids = {n.getID() for n in net.getNodes()}
    assert ids == {f"{c}{r}" for c in "ABCDEFGHIJ" for r in range(10)}
    assert all(e.getID() == e.getFromNode().getID() + e.getToNode().getID() for e in net.getEdges())
    walls = set(wall_junctions())
    expected = {e.getID() for e in net.getEdges()
                if e.getFromNode().getID() in walls or e.getToNode().getID() in walls}
    schedule = sumocfg_closures(cfg)
    assert {c.target for c in schedule} == expected
    assert all(c.begin_s == 0 and c.end_s >= 3600 for c in schedule)


def test_district10_with_closures_equals_paper_grid():
    cfg = sumo_nets.scenario_path("district10")
    net = load_network(cfg)
    sumocfg_closures(cfg).apply(net, 0.0)
    topo, grid = net.topology, GridMap(PAPER_MAP).topology
    touched = np.zeros(topo.n_nodes, dtype=bool)
    touched[topo.arc_src[~topo.closed]] = True
    touched[topo.arc_dst[~topo.closed]] = True
    live = {_cell_of_junction(topo.node_ids[i]) for i in np.flatnonzero(touched)}
    assert live == set(grid.node_ids)
    walls = {topo.node_ids[i] for i in np.flatnonzero(~touched)}
    assert walls == set(wall_junctions())
    sumo_open = {(_cell_of_junction(topo.node_ids[u]), _cell_of_junction(topo.node_ids[v]))
                 for u, v in zip(topo.arc_src[~topo.closed], topo.arc_dst[~topo.closed], strict=True)}
    grid_open = {(grid.node_ids[u], grid.node_ids[v])
                 for u, v in zip(grid.arc_src, grid.arc_dst, strict=True)}
    assert sumo_open == grid_open
    # Same moves and O_local bits node by node, and coordinates scaled by the block length.
    order = np.array([topo.node_index(junction_of_cell(*map(int, c.split(","))))
                      for c in grid.node_ids])
    np.testing.assert_array_equal(topo.blocked_bits()[order], grid.blocked_bits())
    np.testing.assert_array_equal(topo.xy[order], 100 * grid.xy)
    sumo_moves = topo.move_table()[order, :4]
    grid_moves = grid.move_table()[:, :4]
    assert np.all((sumo_moves < 0) == (grid_moves < 0))
    grid_node = np.full(topo.n_nodes, -1)
    grid_node[order] = np.arange(order.size)
    np.testing.assert_array_equal(grid_node[sumo_moves[sumo_moves >= 0]], grid_moves[grid_moves >= 0])


def test_district10_background_routes_avoid_closed_edges():
    cfg = sumo_nets.scenario_path("district10")
    closed = {c.target for c in sumocfg_closures(cfg)}
    routes = ET.parse(config_files(cfg, "route-files")[0]).getroot()
    vehicles = routes.findall("vehicle")
    assert 900 <= len(vehicles) <= 1800  # one every 2-4 s over 3600 s
    used = {e for v in vehicles for e in v.find("route").get("edges").split()}
    assert used and not used & closed


def test_irregular_has_one_way_multilane_tls_and_gui_only_section():
    cfg = sumo_nets.scenario_path("irregular")
    assert ET.parse(cfg).getroot().find("gui_only") is not None
    net = sumolib.net.readNet(str(config_files(cfg, "net-file")[0]))
    assert 60 <= len(net.getNodes()) <= 150
    pairs = {(e.getFromNode().getID(), e.getToNode().getID()) for e in net.getEdges()}
    one_way = [p for p in pairs if p[::-1] not in pairs]
    assert len(one_way) >= 5
    car_lanes = [sum(lane.allows("delivery") for lane in e.getLanes()) for e in net.getEdges()]
    assert max(car_lanes) >= 2 and min(car_lanes) >= 1
    assert len(net.getTrafficLights()) >= 5
    assert any(not lane.allows("delivery") for e in net.getEdges() for lane in e.getLanes())
    assert len(sumocfg_closures(cfg)) >= 1


@pytest.mark.slow
def test_generate_reproduces_bundled_files_byte_for_byte(tmp_path):
    from pgmarl_sumo.sumo_nets.generate import main

    main(["--out", str(tmp_path)])
    for name in sumo_nets.BUNDLED:
        here = sumo_nets.scenario_dir(name)
        files = sorted(p.name for p in here.iterdir())
        assert files == sorted(p.name for p in (tmp_path / name).iterdir())
        match, mismatch, errors = filecmp.cmpfiles(here, tmp_path / name, files, shallow=False)
        assert not mismatch and not errors, (name, mismatch, errors)


@pytest.mark.slow
@pytest.mark.parametrize("name", sumo_nets.BUNDLED)
def test_sumo_runs_bundled_scenario(name):
    import sumo

    binary = f"{sumo.SUMO_HOME}/bin/sumo"
    cfg = sumo_nets.scenario_path(name)
    proc = subprocess.run([binary, "-c", str(cfg), "--end", "900", "--no-warnings"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Error" not in proc.stderr


def test_generate_city_into_a_relative_folder(tmp_path, monkeypatch):
    """SUMO's tools run in other folders: a relative ``--out`` must still name the net they read."""
    from pgmarl_sumo.sumo_nets.generate import main

    monkeypatch.chdir(tmp_path)
    main(["--city", "30", "--out", "examples"])
    cfg = tmp_path / "examples" / "city" / "city.sumocfg"
    assert config_files(cfg, "net-file") == [cfg.parent / "city.net.xml"]
    assert (cfg.parent / "city.rou.xml").stat().st_size > 0
    assert (cfg.parent / "closures.csv").read_text(encoding="utf-8").count("\n") == 5
