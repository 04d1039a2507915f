"""Portable run folders: the manifest finds its inputs relative to the folder, so a moved folder
replays and repeats from any directory, and reading it back gives the same report."""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings
from pathlib import Path

import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.errors import InputError, InputWarning
from pgmarl_sumo.runs.manifest import input_path, input_records, portable
from pgmarl_sumo.sumo_nets import scenario_dir, scenario_path


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_an_input_is_found_beside_the_folder_then_where_it_was(tmp_path) -> None:
    data = tmp_path / "project" / "tasks.csv"
    data.parent.mkdir()
    data.write_text("task_id,edge,pos,service_s\n")
    run = tmp_path / "project" / "runs" / "a"
    run.mkdir(parents=True)
    sha = hashlib.sha256(data.read_bytes()).hexdigest()
    entry = {"role": "tasks_file", "absolute": str(data), "sha256": sha}
    manifest = portable({"inputs": [entry]}, run)
    assert manifest["inputs"][0]["path"] == "../../tasks.csv"
    moved = tmp_path / "moved"
    shutil.move(tmp_path / "project", moved)
    found = input_path(moved / "runs" / "a" / "manifest.json", manifest, "tasks_file", "ignored")
    assert found == moved / "runs" / "a" / "../../tasks.csv" and found.is_file()
    (moved / "tasks.csv").write_text("task_id,edge,pos,service_s\nt0,E,1,30\n")
    with pytest.warns(InputWarning, match="tasks_file .* has changed since the run"):
        input_path(moved / "runs" / "a" / "manifest.json", manifest, "tasks_file", "ignored")
    (moved / "tasks.csv").unlink()
    with pytest.raises(InputError, match="tasks_file ../../tasks.csv: not found beside the run folder"):
        input_path(moved / "runs" / "a" / "manifest.json", manifest, "tasks_file", "ignored")
    old = {"inputs": {str(data): "0" * 64}}  # a manifest from before: the recorded value as it was
    assert input_path(run / "manifest.json", old, "tasks_file", "tasks.csv") == Path("tasks.csv")


def test_a_bundled_scenario_is_recorded_by_name() -> None:
    from pgmarl_sumo.sumo.config import RunConfig

    records = input_records(RunConfig())
    assert records[0]["role"] == "scenario" and records[0]["bundled"] == "district10"
    assert {"net", "route", "additional", "closures"} <= {r["role"] for r in records}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the bundled file is the recorded one: no warning
        found = input_path(Path("/nowhere/manifest.json"), {"inputs": records}, "scenario", "x")
    assert found == scenario_path("district10")


@pytest.fixture(scope="module")
def moved_run(tmp_path_factory) -> Path:
    """A run on a copy of district10 in a project folder, which is then moved elsewhere."""
    root = tmp_path_factory.mktemp("portable")
    project = root / "project"
    shutil.copytree(scenario_dir("district10"), project / "city")
    out = project / "runs" / "city"
    assert main(["run", str(project / "city" / "district10.sumocfg"), "--episodes", "1", "--horizon", "300",
                 "--strategies", "hungarian-bfs-replan,nexthop", "--out", str(out), "--quiet"]) == 0
    shutil.move(project, root / "moved")
    (root / "elsewhere").mkdir()
    return root / "moved" / "runs" / "city"


@pytest.mark.slow
def test_a_moved_folder_replays_from_another_directory_and_keeps_its_files(moved_run, monkeypatch,
                                                                            capsys) -> None:
    monkeypatch.chdir(moved_run.parents[2] / "elsewhere")
    before = _files(moved_run)
    assert not (moved_run.parents[2] / "project").exists()
    assert main(["replay", str(moved_run), "--strategy", "nexthop"]) == 0, capsys.readouterr().err
    after = _files(moved_run)
    assert {k: after[k] for k in before} == before  # every original file byte-identical
    assert sorted(set(after) - set(before)) == ["replay_nexthop_0.gif", "replays.html"]
    manifest = json.loads((moved_run / "manifest.json").read_text())
    scenario = next(e for e in manifest["inputs"] if e["role"] == "scenario")
    assert scenario["path"] == "../../city/district10.sumocfg" and "bundled" not in scenario


@pytest.mark.slow
def test_from_manifest_of_a_moved_folder_repeats_the_run(moved_run, monkeypatch, capsys) -> None:
    elsewhere = moved_run.parents[2] / "elsewhere"
    monkeypatch.chdir(elsewhere)
    manifest = str(moved_run / "manifest.json")
    assert main(["run", "--from-manifest", manifest, "--out", "again", "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err
    for name in ("episodes.csv", "tasks.csv", "closures.csv"):
        assert (elsewhere / "again" / name).read_bytes() == (moved_run / name).read_bytes(), name


@pytest.mark.slow
def test_a_saved_folder_reads_back_into_the_same_report(moved_run) -> None:
    from pgmarl_sumo.runs.sumo_run import SumoReport

    report = SumoReport.load(moved_run)
    assert report.config.scenario == moved_run / "../../city/district10.sumocfg"
    assert len(report.episodes) == 2 and len(report.trajectories) and len(report.tasks)
    assert report.summary() == (moved_run / "summary.md").read_text()
    assert set(report.sumo_outputs) == {"hungarian-bfs-replan-0", "nexthop-0"}
    text = repr(report)
    assert len(text) < 300 and text.startswith("SumoReport(district10: 2 strategies × 1 episodes")
    page = report._repr_html_()
    assert "<table>" in page and "Against <code>hungarian-bfs-replan</code>" in page
    with pytest.raises(InputError, match="not a run output folder"):
        SumoReport.load(moved_run / "sumo")
