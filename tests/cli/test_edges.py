"""``pgmarl-sumo edges``: the edge ids to close, with street names, nearest first on request."""

from __future__ import annotations

import pytest

from pgmarl_sumo.cli.main import main


def test_edges_lists_every_edge_of_the_scenario(capsys) -> None:
    assert main(["edges"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["edge", "street", "reverse", "length_m", "lanes", "fleet"]
    assert len(lines) == 1 + 360 and lines[1].split()[:3] == ["A0A1", "-", "A1A0"]


def test_edges_near_a_point_come_nearest_first(capsys) -> None:
    assert main(["edges", "district10", "--near", "400,400", "--limit", "4"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert len(rows) == 4 and {r[0] for r in rows} <= {"D4E4", "E4D4", "E3E4", "E4E3", "E4E5", "E5E4",
                                                        "E4F4", "F4E4"}
    distances = [float(r[-1]) for r in rows]
    assert distances == sorted(distances) and distances[0] < 20


def test_edges_filters_by_name_or_id(capsys) -> None:
    assert main(["edges", "--name", "j9"]) == 0
    rows = capsys.readouterr().out.splitlines()[1:]
    assert rows and all("J9" in r.split()[0] for r in rows)


@pytest.mark.parametrize(("args", "needle"), [
    (["--near", "abc"], "argument --near: expected X,Y"),
    (["--near", "1,nan"], "argument --near: expected finite X,Y"),
    (["--limit", "0"], "argument --limit: must be at least 1"),
    (["--name", "zzz"], "--name 'zzz': no edge of district10.sumocfg has it"),
    (["--vclass", "lorry"], "--vclass: unknown SUMO vehicle class 'lorry'"),
    (["nowhere.sumocfg"], "nowhere.sumocfg: scenario file not found"),
])
def test_bad_edges_options_are_one_line(capsys, args, needle) -> None:
    assert main(["edges", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
