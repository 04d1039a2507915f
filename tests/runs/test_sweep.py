"""``pgmarl-sumo sweep``: TOML checks (one line, exit 2, nothing written), local vs Ray, kill then resume."""

from __future__ import annotations

import itertools
import json
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.runs.executor import open_work, run_jobs
from pgmarl_sumo.runs.ray_executor import ray_backend
from pgmarl_sumo.runs.sweep import SweepReport, cell_folder, load_sweep, run_sweep

EXE = str(Path(sys.executable).with_name("pgmarl-sumo"))
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SMALL = """
[axes]
scenarios = ["district10", "irregular"]
strategies = ["hungarian-bfs-replan", "nexthop"]
seeds = 2
fleet = 2
tasks = 3

[options]
horizon_s = 300
episodes = 1
"""
#: Report files that must not depend on the backend or on interruptions (timing.csv and the manifest may).
RESULTS = ["episodes.csv", "tasks.csv", "closures.csv"]


def _toml(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return path


def test_the_grid_has_one_cell_per_scenario_seed_closure_set_fleet_and_task_count(tmp_path):
    sweep = load_sweep(_toml(tmp_path, SMALL.replace("fleet = 2", "fleet = [2, 3]")
                             + '\n[options.q]\ngamma = 0.9\n'), tmp_path / "out")
    assert len(sweep.cells) == 2 * 2 * 2
    assert {(c.cfg.scenario.stem, c.run_seed, c.cfg.fleet) for c in sweep.cells} == {
        (s, seed, f) for s in ("district10", "irregular") for seed in (0, 1) for f in (2, 3)}
    cfg = sweep.cells[0].cfg
    assert cfg.horizon_s == 300 and cfg.strategies == ("hungarian-bfs-replan", "nexthop")
    assert cfg.q.gamma == cfg.rewards.gamma == 0.9
    assert sweep.cells[0].cfg.closures and sweep.cells[0].closure_set == "default"


def test_a_setting_is_named_by_the_fleet_and_tasks_it_runs(tmp_path):
    text = SMALL.replace("fleet = 2\ntasks = 3\n", "")
    text = text.replace("episodes = 1", "episodes = 1\nfleet = 5\ntasks = 7")
    cells = load_sweep(_toml(tmp_path, text), tmp_path / "out").cells
    assert {(c.cfg.fleet, c.cfg.tasks) for c in cells} == {(5, 7)}
    assert all(" N=5 M=7" in c.setting for c in cells)


def test_closure_info_weight_and_demand_are_axes_or_options(tmp_path):
    text = SMALL.replace("tasks = 3", 'tasks = 3\nclosure_info = ["global", "local:30"]\ndemand = [1, 3]')
    sweep = load_sweep(_toml(tmp_path, text + 'weight = "traveltime"\n'), tmp_path / "out")
    assert len(sweep.cells) == 2 * 2 * 2 * 2
    assert {(c.cfg.closure_info, c.cfg.demand, c.cfg.weight) for c in sweep.cells} == {
        (i, d, "traveltime") for i in ("global", "local:30") for d in (1.0, 3.0)}
    assert "closure_info=local:30 demand=3" in sweep.cells[-1].label
    assert "closure_info" not in load_sweep(_toml(tmp_path, SMALL), tmp_path / "out").cells[0].label
    with pytest.raises(InputError, match=r"options.demand: unknown key \(an axis"):
        load_sweep(_toml(tmp_path, text + "demand = 2\n"), tmp_path / "out")


@pytest.mark.parametrize(("edit", "key"), [
    ("\nextra = 1\n", "extra"),
    ("\n[axes2]\n", "axes2"),
    (("seeds = 2", "seeds = 2\ncolour = 1"), "axes.colour"),
    ("\nhorizon = 5\n", "options.horizon"),
    ("\nseed = 5\n", "options.seed"),
    ("\nhorizon_s = 0\n", None),  # TOML itself: the key is defined twice
    (("horizon_s = 300", 'horizon_s = "long"'), "options.horizon_s"),
    (("fleet = 2", "fleet = 0"), "axes.fleet"),
    (("seeds = 2", "seeds = 0"), "axes.seeds"),
    (("seeds = 2", 'seeds = ["a"]'), "axes.seeds"),
    (('"nexthop"]', '"nexthop", "teleport"]'), "axes.strategies"),
    (('"irregular"]', '"atlantis"]'), "axes.scenarios"),
    (("tasks = 3", 'tasks = 3\nclosures = [["E4F4@30"]]'), "axes.closures: --close"),
    (("tasks = 3", 'tasks = 3\nclosures = ["missing.csv"]'), "axes.closures"),
    ("\n[options.q]\nepisodez = 3\n", "options.q.episodez"),
    (("tasks = 3", 'tasks = 3\nclosure_info = ["global", "delayed:abc"]'), "axes.closure_info: must be"),
    ("\nclosure_info = \"local:x\"\n", "options.closure_info: must be global"),
    (("tasks = 3", 'tasks = 3\nweight = ["foo"]'), "axes.weight"),
    (("tasks = 3", 'tasks = 3\ndemand = ["3"]'), "axes.demand"),
    ("[axes", None),
    (("seeds = 2", "seeds = 100000000"), "axes.seeds: a count must be 1 to 1000, got 100000000"),
    (("seeds = 2", f"seeds = {list(range(1001))}"), "axes.seeds: lists 1001 values (at most 1000)"),
    (("fleet = 2\ntasks = 3", f"fleet = {list(range(1, 101))}\ntasks = {list(range(1, 101))}"),
     "axes: the grid has 40,000 cells"),
    (("episodes = 1", "episodes = 30000"), "axes: the grid has 240,000 jobs"),
    ("\nsumo_args = '--seed \"1'\n", "options.sumo_args: '--seed \"1': no closing quotation"),
    ("\nsumo_args = \"--end 60\"\n", "options.sumo_args: --end: the runner sets it; use --horizon"),
])
def test_a_bad_sweep_file_is_one_line_naming_file_and_key_exit_2_nothing_written(tmp_path, capsys, edit, key):
    text = SMALL.replace(*edit) if isinstance(edit, tuple) else SMALL + edit
    assert text != SMALL
    path, out = _toml(tmp_path, text), tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "Traceback" not in err
    assert key is None or key in err
    assert not out.exists()


def test_report_trains_nothing_and_counts_an_untrained_row_as_not_run(tmp_path):
    """``--report`` only reads what was saved: a learned row whose policy was never trained is
    reported as not run, not trained first (on a study that meant hours before a report)."""
    one = SMALL.replace('["district10", "irregular"]', '["district10"]').replace("seeds = 2", "seeds = 1")
    first = _toml(tmp_path, one.replace('["hungarian-bfs-replan", "nexthop"]', '["nexthop"]'))
    out = tmp_path / "out"
    assert main(["sweep", str(first), "--out", str(out), "--quiet"]) == 0
    both = tmp_path / "both.toml"
    both.write_text(one.replace('["hungarian-bfs-replan", "nexthop"]', '["nexthop", "pgmarl"]'))
    assert main(["sweep", str(both), "--out", str(out), "--report"]) == 0
    jobs = json.loads((out / "report" / "manifest.json").read_text())["jobs"]
    assert jobs == {"total": 2, "resumed": 1, "run": 0, "missing": 1}
    assert not list(out.rglob("*.npz"))
    summary = (out / "report" / "summary.md").read_text()  # a job not run yet is neither run nor failed
    assert "1 of its 2 jobs not run yet." in summary and "| nexthop |" in summary
    assert "ended with an error" not in summary and "## Failed jobs" not in summary


def test_report_before_any_run_and_address_without_ray_are_refused(tmp_path, capsys):
    path = _toml(tmp_path, SMALL)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--report"]) == 2
    assert main(["sweep", str(path), "--address", "auto"]) == 2
    assert capsys.readouterr().err.count("\n") == 2
    assert not (tmp_path / "out").exists()


def test_a_folder_with_results_needs_resume_or_report(tmp_path, capsys):
    path, out = _toml(tmp_path, SMALL), tmp_path / "out"
    (open_work(out, resume=False) / "results" / "x.json").write_text("{}")
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert "--resume runs only the missing jobs" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["results", "work.json"]


def test_ray_backend_without_ray_installed_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    path, out = _toml(tmp_path, SMALL), tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--backend", "ray"]) == 2
    err = capsys.readouterr().err
    assert err == 'pgmarl-sumo: error: --backend ray: Ray is not installed; pip install "pgmarl-sumo[ray]"\n'
    assert not (tmp_path / "out").exists()


ROWS = """
[axes]
scenarios = ["district10"]
seeds = [3, 4]
demand = [1, 2]

[[rows]]
label = "replan (late)"
strategy = "hungarian-bfs-replan"

[[rows]]
label = "replan (dispatch)"
strategy = "hungarian-bfs-replan"
options = { commit = "dispatch" }

[[rows]]
strategy = "nexthop"

[options]
episodes = 3
"""


def test_rows_with_their_own_options_become_cells_of_one_setting_on_the_same_episodes(tmp_path):
    sweep = load_sweep(_toml(tmp_path, ROWS), tmp_path / "out")
    assert len(sweep.cells) == 2 * 2 * 2  # seeds x demand x (two option sets of rows)
    assert len({c.setting for c in sweep.cells}) == 2 and all("demand=" in c.setting for c in sweep.cells)
    late = [c for c in sweep.cells if c.cfg.commit == "late"]
    assert {c.cfg.strategies for c in late} == {("hungarian-bfs-replan", "nexthop")}
    assert dict(late[0].rows) == {"hungarian-bfs-replan": "replan (late)"}
    dispatch = next(c for c in sweep.cells if c.cfg.commit == "dispatch" and c.setting == late[0].setting
                    and c.run_seed == late[0].run_seed)
    assert dispatch.cfg.strategies == ("hungarian-bfs-replan",) and dispatch.cfg.demand == late[0].cfg.demand
    # one seed draws the same episodes in every cell of a setting
    assert replace(dispatch.cfg, commit="late", strategies=late[0].cfg.strategies) == late[0].cfg


@pytest.mark.parametrize(("edit", "key"), [
    (("[[rows]]\nstrategy = \"nexthop\"", "[[rows]]\nstrategy = \"nexthop\"\nlabel = \"replan (late)\""),
     "rows[2].label"),
    (("demand = [1, 2]", "demand = [1, 2]\nstrategies = [\"nexthop\"]"), "rows"),
    (('options = { commit = "dispatch" }', 'options = { demand = 3 }'), "rows[1].options.demand"),
    (('options = { commit = "dispatch" }', 'options = { commit = "never" }'), "options.commit"),
    (('options = { commit = "dispatch" }', 'colour = 1'), "rows[1].colour"),
    (('options = { commit = "dispatch" }', 'options = { fleet = 4 }'), "rows[1].options.fleet"),
    (('options = { commit = "dispatch" }', 'options = { service_s = 5 }'), "rows[1].options.service_s"),
    (("demand = [1, 2]", 'demand = ["x"]'), "axes.demand"),
])
def test_bad_rows_are_one_line_naming_the_key(tmp_path, capsys, edit, key):
    text = ROWS.replace(*edit)
    assert text != ROWS
    assert main(["sweep", str(_toml(tmp_path, text)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and key in err and not (tmp_path / "out").exists()


def _verdict_report(learned_ratio: dict[str, float], fails_hardest: int = 0) -> SweepReport:
    """Rows on 20 paired episodes; each learned row fails the ``fails_hardest`` hardest (the horizon)."""
    rng = np.random.default_rng(0)
    rows = []
    for seed, episode in itertools.product((0, 1), range(10)):
        base = 300 + 50 * rng.random() + 100 * (seed * 10 + episode < fails_hardest)
        for name, ratio in {"planner": 1.0, **learned_ratio}.items():
            noise = 1 + 0.01 * rng.standard_normal()
            failed = name != "planner" and seed * 10 + episode < fails_hardest
            rows.append({"setting": "s", "run_seed": seed, "episode": episode, "strategy": name,
                         "makespan_s": 1800.0 if failed else base * ratio * noise, "success": not failed,
                         "error": None})
    return SweepReport(pd.DataFrame(rows), *[pd.DataFrame()] * 4, {}, [], learned=tuple(learned_ratio))


def test_the_overview_gives_each_row_its_mean_over_finished_episodes_per_setting():
    rows = [{"scenario": "d.sumocfg", "setting": f"d closures=default N=3 M=6 demand={d}", "strategy": name,
             "episode": e, "makespan_s": 100.0 * d + e + (50 if name == "b" else 0), "success": ok(e),
             "error": err}
            for d in (1, 3) for e in range(4)
            for name, ok, err in (("a", lambda e: True, None), ("b", lambda e: e < 2, None),
                                  ("c", lambda e: None, "not run yet"))]
    text = "\n".join(SweepReport(pd.DataFrame(rows), *[pd.DataFrame()] * 4, {}, []).overview())
    assert "| row | demand=1 | demand=3 |" in text  # the settings' common prefix is dropped
    assert "| a | 102 (4/4) | 302 (4/4) |" in text
    assert "| b | 150 (2/4) | 350 (2/4) |" in text  # finished episodes only: 0 and 1
    assert "| c |" not in text  # a row not run yet is left out


def test_the_verdict_compares_each_learned_row_with_its_toughest_opponent():
    report = _verdict_report({"learned": 0.9, "weak": 1.2})
    table = report.verdict_table().set_index("row")
    assert set(table.index) == {"learned", "weak"}  # learned rows are not each other's opponents
    assert table.at["learned", "toughest"] == "planner" and table.at["learned", "verdict"] == "beats it"
    assert table.at["learned", "n_paired"] == 20  # paired on (seed, episode), not on episode alone
    assert table.at["weak", "verdict"] == "loses"
    even = _verdict_report({"learned": 1.0}).verdict_table().iloc[0]
    assert even.verdict == "no clear difference" and even.low < 1 < even.high


def test_a_learned_row_that_fails_its_hardest_episodes_is_never_beats():
    """20% faster on the episodes it finishes, failing the 3 hardest: censoring them (the old rule)
    crowned it; counted at the horizon, with its lower success, it does not beat the planner."""
    report = _verdict_report({"learned": 0.8}, fails_hardest=3)
    r = report.verdict_table().iloc[0]
    assert r.censored_high < 1 and r.n_both_finished == 17  # what the old rule called "beats it"
    assert r.verdict != "beats it" and r.only_it_failed == 3 and r.success == pytest.approx(0.85)
    assert "| 85% / 100% |" in "\n".join(report.verdicts())


def _frames(report_dir: Path) -> dict[str, pd.DataFrame]:
    out = {f: pd.read_csv(report_dir / f) for f in RESULTS}
    out["trajectories"] = pd.read_parquet(report_dir / "trajectories.parquet")
    return out


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    sweep = load_sweep(_toml(tmp, SMALL), tmp / "out")
    report = run_sweep(sweep, workers=2, progress=False)
    return sweep, report, report.save(sweep.out / "report")


@pytest.mark.slow
def test_local_sweep_runs_every_job_and_puts_the_axes_in_the_report(local_sweep):
    _, report, folder = local_sweep
    ep = pd.read_csv(folder / "episodes.csv")
    assert len(ep) == 8 and (ep.error.isna()).all()
    assert list(ep.columns[:4]) == ["setting", "cell", "run_seed", "closure_set"]
    assert ep.groupby(["scenario", "run_seed", "strategy"]).size().eq(1).all()
    assert json.loads((folder / "manifest.json").read_text())["jobs"] == {
        "total": 8, "resumed": 0, "run": 8, "missing": 0}


@pytest.mark.slow
def test_ray_backend_gives_the_same_report_as_local_processes(local_sweep, local_ray, tmp_path):
    sweep, _, local = local_sweep
    report = run_sweep(load_sweep(sweep.path, tmp_path / "out"), backend="ray", progress=False)
    assert not (tmp_path / "out" / "runners").exists()  # the actors' own folders, removed at the end
    folder = report.save(tmp_path / "out" / "report")
    assert report.manifest["backend"] == "ray" and report.manifest["jobs"]["run"] == 8
    for name, frame in _frames(local).items():
        pd.testing.assert_frame_equal(frame, _frames(folder)[name], obj=name)


@pytest.mark.slow
def test_an_interrupted_sweep_reports_what_it_has_and_resumes_only_the_missing_jobs(local_sweep, tmp_path):
    sweep, _, local = local_sweep
    out = tmp_path / "out"
    args = [EXE, "sweep", str(sweep.path), "--out", str(out), "--workers", "1", "--quiet"]
    run = subprocess.Popen(args, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 300
    while not list((out / "results").glob("[!.]*.json")):  # then 7 jobs are left: the stop lands amid them
        assert run.poll() is None and time.monotonic() < end, run.stderr.read() if run.poll() else "timeout"
        time.sleep(0.05)
    run.send_signal(signal.SIGTERM)
    assert run.wait(60) == 143
    done = len(list((out / "results").glob("[!.]*.json")))
    assert 1 <= done < 8 and not (out / "report").exists()

    partial = subprocess.run([*args, "--report"], capture_output=True, text=True, timeout=300)
    assert partial.returncode == 0, partial.stderr
    jobs = json.loads((out / "report" / "manifest.json").read_text())["jobs"]
    assert jobs == {"total": 8, "resumed": done, "run": 0, "missing": 8 - done}

    resumed = subprocess.run([*args, "--resume"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    jobs = json.loads((out / "report" / "manifest.json").read_text())["jobs"]
    assert jobs == {"total": 8, "resumed": done, "run": 8 - done, "missing": 0}
    for name, frame in _frames(local).items():
        pd.testing.assert_frame_equal(frame, _frames(out / "report")[name], obj=name)


@pytest.mark.slow
def test_on_ray_a_killed_worker_fails_its_job_only_and_is_tried_again_on_resume(local_ray, tmp_path):
    from test_executor import runs, toy_job

    log = tmp_path / "log"
    jobs, keys = [(n, 0.0, str(log)) for n in ("a", "die", "b")], ["a", "die", "b"]
    work = open_work(tmp_path / "w", resume=False)
    out = run_jobs(toy_job, jobs, keys, work, workers=2, backend=ray_backend())
    assert out[1] == {"error": "worker killed by SIGKILL"}
    assert [out[0]["name"], len(out[2]["frame"])] == ["a", 1]
    assert sorted(p.name for p in (work / "results").glob("*.json")) == ["a.json", "b.json"]
    again = run_jobs(toy_job, jobs, keys, open_work(work, resume=True), workers=2, backend=ray_backend())
    assert again[1] == {"error": "worker killed by SIGKILL"} and again[0]["name"] == "a"
    assert sorted(runs(log)) == ["a", "b", "die", "die"]


def test_default_closures_of_a_scenario_path_are_the_closures_csv_beside_it(tmp_path):
    from pgmarl_sumo.sumo_nets import scenario_dir

    copy = tmp_path / "copy"
    shutil.copytree(scenario_dir("district10"), copy)
    text = SMALL.replace('["district10", "irregular"]', '["copy/district10.sumocfg"]')
    cell = load_sweep(_toml(tmp_path, text), tmp_path / "out").cells[0]
    assert cell.closure_set == "default" and len(cell.cfg.closures) == len(
        (copy / "closures.csv").read_text().splitlines()) - 1 > 0
    (copy / "closures.csv").unlink()
    assert load_sweep(_toml(tmp_path, text), tmp_path / "out").cells[0].cfg.closures == ()


#: what the study's rows set for themselves; every other field is the setting's
ROW_OPTIONS = ("strategies", "training", "q", "rewards", "commit")


def _shipped_study(tmp_path: Path, name: str):
    """``examples/NAME`` loaded beside a copy of district10 that stands in for the generated city."""
    from pgmarl_sumo.sumo_nets import scenario_dir

    if not (tmp_path / "city").exists():
        shutil.copytree(scenario_dir("district10"), tmp_path / "city")
        shutil.copy(scenario_dir("district10") / "district10.sumocfg", tmp_path / "city" / "city.sumocfg")
    return load_sweep(_toml(tmp_path, (EXAMPLES / name).read_text()), tmp_path / "out")


@pytest.mark.parametrize("name", ["study.toml", "study-reduced.toml", "study-city-reduced.toml"])
def test_the_shipped_study_files_define_every_row_on_shared_episodes(tmp_path, name):
    sweep = _shipped_study(tmp_path, name)
    rows = {label for c in sweep.cells for label in dict(c.rows).values()} | {
        s for c in sweep.cells for s in c.cfg.strategies if s not in dict(c.rows)}
    assert {"pgmarl (grid-trained)", "pgmarl (SUMO-trained)", "learned yielding (SUMO-trained)", "nexthop",
            "hungarian-bfs", "replan (late)", "replan (dispatch)", "vrp", "sumo-taxi"} <= rows
    for setting in {c.setting for c in sweep.cells}:
        cells = [c for c in sweep.cells if c.setting == setting]
        for seed in {c.run_seed for c in cells}:  # one seed, one episode draw for every row
            same = {tuple((f.name, getattr(c.cfg, f.name)) for f in fields(c.cfg)
                          if f.name not in ROW_OPTIONS) for c in cells if c.run_seed == seed}
            assert len(same) == 1
    trained_in_sumo = [c for c in sweep.cells if c.cfg.training == "sumo"]
    assert trained_in_sumo and all(c.cfg.q.episodes <= 300 for c in trained_in_sumo)


def test_the_shaping_file_adds_one_row_to_the_study_and_shares_its_cells(tmp_path):
    """Resumed into the study's folder, study-shaping.toml finds every cell of the study's rows."""
    study, shaping = (_shipped_study(tmp_path, n).cells for n in ("study.toml", "study-shaping.toml"))
    folders = {cell_folder(c) for c in study}
    new = [c for c in shaping if cell_folder(c) not in folders]
    assert len(shaping) - len(new) == 3 * 2 * 3 and {c.cfg.sumo_shaping for c in new} == {"paper"}
    assert [c.cfg.strategies for c in new] == [("pgmarl",)] * 6


def test_the_documented_pairing_snippet_runs_on_a_sweep_report(tmp_path, monkeypatch, capsys):
    page = (Path(__file__).resolve().parents[2] / "docs" / "sweeps.md").read_text()
    code = re.search(r"## Pairing rows of a report.*?```python\n(.*?)```", page, re.S).group(1)
    report = _verdict_report({"learned": 0.9}).episodes.replace({"strategy": {"planner": "nexthop"}})
    (tmp_path / "runs" / "study" / "report").mkdir(parents=True)
    report.to_csv(tmp_path / "runs" / "study" / "report" / "episodes.csv", index=False)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/sweeps.md", "exec"), {})
    out = capsys.readouterr().out
    learned = next(line for line in out.splitlines() if line.startswith("learned"))
    assert 0.85 < float(learned.split()[1]) < 0.95 and learned.split()[-1] == "20"  # 20 (seed, episode) pairs
