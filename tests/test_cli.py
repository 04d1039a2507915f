"""Bad input: one line naming the scenario and field, exit 2, no output folder."""

import json

import pytest

from pgmarl_sumo.cli import main

GOOD = {"map": ["....", ".#..", "...."], "agents": [[0, 0]], "tasks": [[2, 3]]}


def with_change(**change):
    item = dict(GOOD)
    item.update(change)
    return {"scenarios": [GOOD, item]}


CASES = [
    (with_change(map=["...", ".."]), "scenario 1: map"),
    (with_change(map=["..x."]), "scenario 1: map"),
    (with_change(agents=[[1, 1]]), "scenario 1: agents[0]"),
    (with_change(tasks=[[5, 0]]), "scenario 1: tasks[0]"),
    (with_change(tasks=[[0, 0]]), "scenario 1: tasks[0]"),
    (with_change(map=["..#.", "..#.", "..#."], tasks=[[0, 3]]), "scenario 1: tasks[0]"),
    (with_change(agents="north"), "scenario 1: agents"),
    ({"scenarios": []}, "'scenarios'"),
]


@pytest.mark.parametrize(("data", "needle"), CASES)
def test_bad_scenario_file_is_one_line_exit_2_and_no_output(tmp_path, capsys, data, needle):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    out = tmp_path / "out"
    code = main(["paper", "--episodes", "5", "--scenarios", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err and str(path) in err
    assert "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == [path]


def test_missing_and_malformed_files(tmp_path, capsys):
    assert main(["paper", "--scenarios", str(tmp_path / "nope.json"), "--quiet"]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["paper", "--scenarios", str(bad), "--quiet"]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_paper_command_writes_the_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["paper", "--episodes", "20", "--tests", "2", "--out", str(out), "--quiet"]) == 0
    assert (out / "eval.csv").exists() and (out / "summary.md").exists()
