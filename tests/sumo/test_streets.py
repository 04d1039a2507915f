"""Streets as a user names them: the edge listing, and street closures of both directions."""

from __future__ import annotations

import pytest
from scenario_factory import plain_net

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.streets import edge_table, expand_streets, street_edges

NODES = {"a": (0.0, 0.0), "b": (100.0, 0.0), "c": (200.0, 0.0), "d": (100.0, 100.0)}
EDGES = [("ab", "a", "b", ""), ("ba", "b", "a", ""), ("bc", "b", "c", ""), ("cb", "c", "b", ""),
         ("bd", "b", "d", "pedestrian"), ("db", "d", "b", "")]
NAMES = {"ab": "Main Street", "ba": "Main Street", "bc": "Main Street", "cb": "Main Street",
         "bd": "Mill Lane", "db": "mill lane"}


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    return plain_net(tmp_path_factory.mktemp("streets") / "town.net.xml", NODES, EDGES, NAMES)


def test_the_edge_table_names_streets_reverses_and_the_fleets_edges(net) -> None:
    table = edge_table(net).set_index("edge")
    assert table.at["ab", "street"] == "Main Street" and table.at["ab", "reverse"] == "ba"
    assert table.at["bd", "fleet"] == False and table.at["db", "fleet"] == True  # noqa: E712
    assert table.at["bc", "length_m"] > 0 and table.at["bc", "lanes"] == 1
    near = edge_table(net, near=(100.0, 90.0))
    assert set(near["edge"][:2]) == {"bd", "db"} and list(near["distance_m"]) == sorted(near["distance_m"])


def test_a_street_is_every_edge_of_its_name_or_an_edge_and_its_reverse(net) -> None:
    assert street_edges(net, "Main Street") == ("ab", "ba", "bc", "cb")
    assert street_edges(net, "main street") == ("ab", "ba", "bc", "cb")  # the one name equal ignoring case
    assert street_edges(net, "bc") == ("bc", "cb")  # by id: both directions of that edge
    with pytest.raises(InputError, match=r"'MILL LANE' is ambiguous: 'Mill Lane', 'mill lane'"):
        street_edges(net, "MILL LANE")
    with pytest.raises(InputError, match=r"'Main Stret': no street .* similar: 'Main Street'"):
        street_edges(net, "Main Stret")


def test_street_closures_become_edge_closures_with_the_same_times(net) -> None:
    closures = (Closure("street:Mill Lane", 30, 600, "--close"), Closure("db", 0, 10))
    out = expand_streets(closures, net)
    assert [(c.target, c.begin_s, c.end_s, c.source) for c in out] == [
        ("bd", 30, 600, "--close"), ("db", 0, 10, "python")]
    with pytest.raises(InputError, match=r"^--close: street 'Nowhere'"):
        expand_streets((Closure("street:Nowhere", 1, 2, "--close"),), net)


def test_run_config_expands_a_street_of_a_bundled_scenario() -> None:
    from pgmarl_sumo.sumo.config import RunConfig

    cfg = RunConfig(closures=(Closure("street:E4F4", 30, 600, "--close"),))
    assert [c.target for c in cfg.closures] == ["E4F4", "F4E4"]
