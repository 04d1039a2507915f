"""The SUMO runner end to end (short horizons on the bundled districts)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.registry import default_names
from pgmarl_sumo.runs.sumo_run import EPISODE_COLUMNS, run_scenario
from pgmarl_sumo.sumo.config import SUMO_TRAINING, RunConfig
from pgmarl_sumo.sumo.sim_outputs import FILES as SUMO_FILES
from pgmarl_sumo.sumo.worker import run_job
from pgmarl_sumo.sumo_nets import scenario_path

pytestmark = pytest.mark.slow

OUT_FILES = ["episodes.csv", "episodes.parquet", "timing.csv", "tasks.csv", "trajectories.parquet",
             "closures.csv", "manifest.json", "summary.md", "boxes.png", "map.png", "policy.npz"]


@pytest.fixture(scope="module")
def district_run(tmp_path_factory):
    cfg = RunConfig(scenario=scenario_path(), fleet=2, tasks=3, horizon_s=600, episodes=1,
                    q=replace(SUMO_TRAINING, episodes=300), workers=2,
                    closures=(Closure("E4F4", 20, 400), Closure("D5D6_0", 20, 400)))
    report = run_scenario(cfg, progress=False)
    return report, report.save(tmp_path_factory.mktemp("sumo") / "out")


def test_every_file_with_the_required_columns(district_run):
    report, out = district_run
    for name in OUT_FILES:
        assert (out / name).stat().st_size > 0, name
    timing = pd.read_csv(out / "timing.csv")
    parts = timing[["setup_s", "loop_s", "compute_s", "sumo_s"]].sum(axis=1)
    assert ((parts - timing.wall_s).abs() <= 0.05 * timing.wall_s).all(), timing
    for job in ("pgmarl-0", "sumo-taxi-0"):
        for name in SUMO_FILES:
            assert (out / "sumo" / job / name).stat().st_size > 0, (job, name)
    trips = ET.parse(out / "sumo" / "pgmarl-0" / "tripinfo.xml").getroot().iter("tripinfo")
    assert sum(t.get("id").startswith("insp") for t in trips) == report.config.fleet
    ep = pd.read_parquet(out / "episodes.parquet")
    assert list(ep.columns) == list(EPISODE_COLUMNS)
    assert set(ep.strategy) == set(default_names("sumo"))
    assert (ep.error == "").all(), ep.error.tolist()
    tasks = pd.read_csv(out / "tasks.csv")
    assert {"task_id", "edge", "pos", "vehicle", "done_at_s", "status"} <= set(tasks.columns)
    assert set(tasks.status) <= {"done", "unreachable", "timeout"}
    traj = pd.read_parquet(out / "trajectories.parquet")
    assert {"time_s", "vehicle", "edge", "pos", "x", "y", "speed", "strategy", "episode"} <= set(traj.columns)
    closures = pd.read_csv(out / "closures.csv")
    assert closures.target.tolist() == ["E4F4", "D5D6_0"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["versions"]["eclipse-sumo"] == "1.28.0"
    assert {"sumo_s", "controller_s", "wall_s", "train_s"} <= set(manifest["timing"])
    summary = (out / "summary.md").read_text()  # every table names a strategy as the CLI does
    assert all(f"| {s} |" in summary for s in default_names("sumo")) and "Auction+BFS" not in summary


def test_reachable_tasks_are_done_by_the_planners(district_run):
    report, _ = district_run
    ep = report.episodes.set_index("strategy")
    for s in ("hungarian-bfs-replan", "sumo-taxi"):
        assert ep.loc[s, "success"] and ep.loc[s, "tasks_done"] == 3, s
    done = report.tasks[report.tasks.status == "done"]
    assert (done.done_at_s > 0).all() and (done.done_at_s <= 600).all()
    assert ep.loc["hungarian-bfs-replan", "collisions"] == 0


def cut_edge() -> str:
    """An edge halfway along the planner's route from A0B0 to J9J8 (district10's walls applied)."""
    from pgmarl_sumo.sumo.adapter import load_network
    from pgmarl_sumo.sumo.rerouters import sumocfg_closures
    from pgmarl_sumo.sumo.routes import TurnRouter

    net = load_network(scenario_path())
    sumocfg_closures(scenario_path()).validate(net).apply(net, 0.0)
    topo = net.topology
    route = TurnRouter(net).route(topo.arc_index("A0B0"), topo.arc_index("J9J8"))
    return topo.arc_ids[route[len(route) // 2]]


def test_closure_on_the_route_costs_the_blind_baseline_and_not_the_replanners(tmp_path):
    """One vehicle whose planned route is cut at t = 5 s until the end."""
    path = tmp_path / "tasks.csv"
    pd.DataFrame({"task_id": ["far"], "edge": ["J9J8"], "pos": [50.0], "service_s": [10.0]}).to_csv(
        path, index=False)
    cfg = RunConfig(scenario=scenario_path(), fleet=1, tasks_file=path, depots=(("A0B0", 10.0),),
                    strategies=("hungarian-bfs", "hungarian-bfs-replan", "pgmarl"),
                    closures=(Closure(cut_edge(), 5, 10_000),), horizon_s=900, episodes=1,
                    q=replace(SUMO_TRAINING, episodes=600), workers=2)
    ep = run_scenario(cfg, progress=False).episodes.set_index("strategy")
    assert (ep.error == "").all(), ep.error.tolist()
    replan = ep.loc["hungarian-bfs-replan"]
    assert replan.success and replan.reroutes >= 1
    assert ep.loc["pgmarl", "success"]
    blind = ep.loc["hungarian-bfs"]
    assert (not blind.success) or blind.makespan_s > replan.makespan_s + 30
    assert ep.loc["pgmarl", "makespan_s"] < blind.makespan_s


def test_irregular_district_with_gui_options_lights_and_one_way_streets_runs():
    cfg = RunConfig(scenario=scenario_path("irregular"), fleet=2, tasks=3, horizon_s=1200, episodes=1,
                    strategies=("hungarian-bfs-replan", "greedy"), workers=2)
    report = run_scenario(cfg, progress=False)
    assert (report.episodes.error == "").all(), report.errors
    assert report.episodes.set_index("strategy").loc["hungarian-bfs-replan", "success"]


def test_a_failing_episode_is_reported_not_raised(tmp_path):
    from pgmarl_sumo.sumo.job import Job

    bad = Job(strategy="hungarian-bfs", episode=0, seed=1, sumocfg=str(tmp_path / "missing.sumocfg"),
              tasks=(), depots=(), closures=(), static_closures=(), horizon_s=10, out_dir=str(tmp_path))
    result = run_job(bad)
    assert "missing.sumocfg" in result["error"]


def test_an_output_folder_with_a_colon_in_its_path_gets_sumo_s_own_files(tmp_path):
    # SUMO reads an output name holding ':' as host:port
    from pgmarl_sumo.cli.main import main

    out = tmp_path / "delayed:60" / "run"
    assert main(["run", "district10", "--episodes", "1", "--strategies", "nexthop", "--fleet", "2",
                 "--tasks", "2", "--horizon", "300", "--out", str(out), "--quiet"]) == 0
    episodes = pd.read_csv(out / "episodes.csv")
    assert episodes.error.isna().all() and episodes.success.all()
    assert {p.name for p in (out / "sumo" / "nexthop-0").iterdir()} >= {"tripinfo.xml", "ssm.xml"}


def test_gui_without_display_says_so(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(InputError, match="no display"):
        run_scenario(RunConfig(scenario=scenario_path(), gui=True), progress=False)


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (Debian package xvfb)")
def test_gui_run_under_a_virtual_display_matches_the_libsumo_run(tmp_path):
    args = ["run", "--episodes", "1", "--strategies", "hungarian-bfs-replan", "--horizon", "300", "--quiet"]
    exe = str(Path(sys.executable).with_name("pgmarl-sumo"))
    gui = subprocess.run(["xvfb-run", "-a", exe, *args, "--gui", "--out", str(tmp_path / "gui")],
                         capture_output=True, text=True, timeout=300)
    assert gui.returncode == 0, gui.stderr[-2000:]
    plain = subprocess.run([exe, *args, "--out", str(tmp_path / "plain")], capture_output=True, text=True,
                           timeout=300)
    assert plain.returncode == 0, plain.stderr[-2000:]
    a = pd.read_csv(tmp_path / "gui" / "episodes.csv")
    b = pd.read_csv(tmp_path / "plain" / "episodes.csv")
    assert a.makespan_s.tolist() == b.makespan_s.tolist() and a.success.all()


def test_a_task_cut_off_waits_for_the_reopening_while_the_vehicle_serves_another(tmp_path):
    tasks = tmp_path / "tasks.csv"
    tasks.write_text("task_id,edge,pos,service_s\ncut,E4F4,50,5\nother,A9A8,50,5\n")
    cfg = RunConfig(scenario=scenario_path(), fleet=1, tasks_file=tasks, depots=(("D4E4", 5.0),), episodes=1,
                    strategies=("hungarian-bfs-replan",), closures=(Closure("E4F4", 3, 200),),
                    horizon_s=900, workers=1)
    report = run_scenario(cfg, progress=False)
    assert report.episodes.success.all(), report.errors
    done = report.tasks.set_index("task_id").done_at_s
    assert done["cut"] >= 200 > done["other"]


def test_a_manifest_from_before_the_tie_rule_repeats_the_solvers_pick(tmp_path):
    """``--from-manifest`` repeats a run: a manifest written before ``ties`` existed ran under the
    solver's pick, one written since names its rule."""
    from pgmarl_sumo.runs.sumo_run import config_from_manifest, config_record

    config = config_record(RunConfig())
    assert config.pop("ties") == "held"
    for extra, rule in (({}, "solver"), ({"ties": "held"}, "held")):
        path = tmp_path / "manifest.json"
        path.write_text(json.dumps({"config": {**config, **extra}}))
        assert config_from_manifest(path).ties == rule
