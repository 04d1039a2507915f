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


@pytest.mark.parametrize(("args", "needle"), [
    (["--close", "NOPE@1:2"], "--close: unknown edge or lane 'NOPE'"),
    (["--close", "E4F4@9:3"], "must exceed begin_s"),
    (["--strategies", "pgmarl,teleport"], "--strategies: unknown 'teleport'"),
    (["--fleet", "0"], "at least 1"),
    (["nowhere.sumocfg"], "nowhere.sumocfg: scenario file not found"),
])
def test_run_rejects_bad_input_before_simulating(tmp_path, capsys, args, needle):
    out = tmp_path / "out"
    assert main(["run", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_run_rejects_a_tasks_file_naming_an_unknown_edge(tmp_path, capsys):
    tasks = tmp_path / "tasks.csv"
    tasks.write_text("task_id,edge,pos,service_s\nt0,A0B0,10,5\nt1,ZZ,3,5\n")
    assert main(["run", "--tasks-file", str(tasks), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert f"{tasks}: line 3: edge: 'ZZ'" in capsys.readouterr().err


def test_train_writes_a_loadable_policy(tmp_path):
    from pgmarl_sumo.policy_file import load_policy

    path = tmp_path / "p.npz"
    assert main(["train", "--grid", "--episodes", "30", "--out", str(path), "--quiet"]) == 0
    policy, meta = load_policy(path)
    assert policy.q.shape == (3, 144, 5) and meta["trained_on"] == "grid"
    assert policy.cfg.state_kind == "next-hop-sign"
