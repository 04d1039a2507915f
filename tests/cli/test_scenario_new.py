"""``pgmarl-sumo scenario new``: a test scenario from SUMO's own tools that ``run`` accepts."""

from __future__ import annotations

import pytest

from pgmarl_sumo.cli.main import main


@pytest.mark.parametrize(("args", "needle"), [
    (["--grid", "1"], "--grid: must be in 2–100, got 1"),
    (["--spider", "2x3"], "--spider arms: must be in 3–64, got 2"),
    (["--spider", "six"], "--spider: expected ARMS or ARMSxCIRCLES"),
    (["--random", "1"], "--random: must be in 2–10000, got 1"),
    (["--vehicles", "0"], "--vehicles: must be in 1–100000, got 0"),
    (["--seed", "-1"], "--seed: must be in 0–2147483647, got -1"),
    (["--grid", "3", "--random", "9"], "not allowed with argument"),
])
def test_bad_values_are_one_line_and_write_nothing(tmp_path, capsys, args, needle) -> None:
    assert main(["scenario", "new", str(tmp_path / "town"), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_an_existing_folder_with_files_is_refused_and_kept(tmp_path, capsys) -> None:
    (tmp_path / "town").mkdir()
    (tmp_path / "town" / "notes.txt").write_text("mine")
    assert main(["scenario", "new", str(tmp_path / "town")]) == 2
    assert "exists and is not an empty folder" in capsys.readouterr().err
    assert [p.name for p in (tmp_path / "town").iterdir()] == ["notes.txt"]


@pytest.mark.slow
def test_a_new_scenario_runs(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["scenario", "new", "town", "--spider", "4x2", "--vehicles", "120", "--seed", "3"]) == 0
    assert sorted(p.name for p in (tmp_path / "town").iterdir()) == [
        "town.net.xml", "town.rou.xml", "town.sumocfg"]
    assert "run it: pgmarl-sumo run town/town.sumocfg" in capsys.readouterr().out
    assert main(["run", "town/town.sumocfg", "--episodes", "1", "--strategies", "hungarian-bfs",
                 "--horizon", "200", "--quiet"]) == 0
    assert (tmp_path / "runs" / "town" / "report.html").is_file()  # --out named after the scenario
