"""``pgmarl-sumo sweep``: TOML checks (one line, exit 2, nothing written), local vs Ray, kill then resume."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pgmarl_sumo.cli import main
from pgmarl_sumo.executor import open_work, run_jobs
from pgmarl_sumo.ray_executor import ray_backend
from pgmarl_sumo.sumo.sweep import load_sweep, run_sweep

EXE = str(Path(sys.executable).with_name("pgmarl-sumo"))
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
    ("[axes", None),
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
    assert list(ep.columns[:3]) == ["cell", "run_seed", "closure_set"]
    assert ep.groupby(["scenario", "run_seed", "strategy"]).size().eq(1).all()
    assert json.loads((folder / "manifest.json").read_text())["jobs"] == {
        "total": 8, "resumed": 0, "run": 8, "missing": 0}


@pytest.mark.slow
def test_ray_backend_gives_the_same_report_as_local_processes(local_sweep, local_ray, tmp_path):
    sweep, _, local = local_sweep
    report = run_sweep(load_sweep(sweep.path, tmp_path / "out"), backend="ray", progress=False)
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
    while len(list((out / "results").glob("*.json"))) < 3:
        assert run.poll() is None and time.monotonic() < end, run.stderr.read() if run.poll() else "timeout"
        time.sleep(0.05)
    run.send_signal(signal.SIGTERM)
    assert run.wait(60) == 143
    done = len(list((out / "results").glob("*.json")))
    assert 3 <= done < 8 and not (out / "report").exists()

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
