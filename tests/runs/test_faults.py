"""Faults in real SUMO runs: a killed worker, SIGTERM then --resume, byte-identical reruns, scripts."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pgmarl_sumo.runs.sumo_run import TIMING_COLUMNS

pytestmark = pytest.mark.slow

EXE = str(Path(sys.executable).with_name("pgmarl-sumo"))
ARGS = ["run", "--strategies", "hungarian-bfs-replan,greedy", "--episodes", "4", "--horizon", "300",
        "--workers", "1", "--quiet"]  # 8 jobs: a stop after the first result lands amid the rest
RESULTS = ["episodes.csv", "episodes.parquet", "tasks.csv", "trajectories.parquet", "closures.csv"]
README = Path(__file__).parents[2] / "README.md"


def _wait_for(cond, timeout: float = 240.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.1)


def _children(pid: int) -> list[int]:
    """The job workers among the children of ``pid`` (not the pre-flight's or a tool's processes)."""
    try:
        kids = [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        return [k for k in kids if b"_child" in Path(f"/proc/{k}/cmdline").read_bytes()]
    except OSError:
        return []


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "out"
    done = subprocess.run([EXE, *ARGS, "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return out


def test_same_seed_gives_byte_identical_result_files_and_timings_apart(reference, tmp_path):
    out = tmp_path / "again"
    done = subprocess.run([EXE, *ARGS, "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in RESULTS:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    assert "compute_s" not in pd.read_csv(out / "episodes.csv").columns
    assert list(pd.read_csv(out / "timing.csv").columns) == list(TIMING_COLUMNS)


def test_from_manifest_repeats_a_run_byte_for_byte(reference, tmp_path):
    manifest = json.loads((reference / "manifest.json").read_text())
    assert manifest["argv"] and manifest["created_utc"] and manifest["inputs"]
    assert all(len(e["sha256"]) == 64 and e["path"] and e["absolute"] for e in manifest["inputs"])
    assert {"depots", "tasks", "sumo_seed"} <= set(manifest["episodes"][0])
    assert any(c["source"].endswith(".xml") for c in manifest["closures"])  # the scenario's own rerouters
    assert all(cmd[0] == "sumo" and "--seed" in cmd for cmd in manifest["sumo_commands"].values())
    out = tmp_path / "again"
    done = subprocess.run([EXE, "run", "--from-manifest", str(reference / "manifest.json"), "--out", str(out),
                           "--quiet"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in RESULTS:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


@pytest.mark.parametrize(("sig", "code", "last"), [(signal.SIGTERM, 143, "pgmarl-sumo: terminated"),
                                                   (signal.SIGINT, 130, "pgmarl-sumo: interrupted")])
def test_a_stopped_run_keeps_finished_episodes_and_resume_recomputes_only_the_rest(
        reference, tmp_path, sig, code, last):
    out = tmp_path / "out"
    results = tmp_path / "out.partial" / "results"
    # Ctrl-C reaches a foreground job, whose SIGINT is not ignored; a shell's background job (CI
    # started with `&`) inherits an ignored SIGINT, so the run gets SIGINT as the terminal gives it
    run = subprocess.Popen([EXE, *ARGS, "--out", str(out)], stderr=subprocess.PIPE, text=True,
                           start_new_session=True, preexec_fn=_default_sigint)
    _wait_for(lambda: results.exists() and len(list(results.glob("[!.]*.json"))) >= 1)
    workers = _children(run.pid)
    os.killpg(run.pid, sig)  # the whole group, as a terminal's Ctrl-C does
    assert run.wait(60) == code
    err = run.stderr.read()
    assert "Traceback" not in err and err.strip().splitlines()[-1] == last
    assert not out.exists() and not list((tmp_path / "out.partial").glob("scratch/*"))
    assert not any(Path(f"/proc/{p}").exists() and "Z" not in Path(f"/proc/{p}/stat").read_text().split()[2]
                   for p in workers)
    kept = len(list(results.glob("[!.]*.json")))
    assert 1 <= kept < 8
    assert subprocess.run([EXE, *ARGS, "--out", str(out)], capture_output=True, timeout=60).returncode == 2
    done = subprocess.run([EXE, *ARGS, "--out", str(out), "--resume"], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    jobs = json.loads((out / "manifest.json").read_text())["jobs"]
    assert jobs == {"total": 8, "resumed": kept, "run": 8 - kept}
    assert not (tmp_path / "out.partial").exists()
    for name in RESULTS:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


def test_a_killed_worker_fails_its_episode_and_the_run_goes_on(tmp_path):
    out = tmp_path / "out"
    run = subprocess.Popen([EXE, *ARGS, "--out", str(out)], stderr=subprocess.PIPE, text=True)
    scratch, results = tmp_path / "out.partial" / "scratch", tmp_path / "out.partial" / "results"

    def amid_a_job() -> bool:  # SUMO's outputs are open and the job's result is not saved yet
        return any((d / "tripinfo.xml").exists() and not (results / f"{d.name}.json").exists()
                   for d in scratch.glob("*"))

    _wait_for(lambda: _children(run.pid) and amid_a_job())  # a worker between two jobs loses none
    os.kill(_children(run.pid)[0], signal.SIGKILL)
    assert run.wait(600) == 0
    ep = pd.read_csv(out / "episodes.csv", keep_default_na=False)
    failed = ep[ep.error != ""]
    assert len(failed) == 1 and failed.error.iloc[0] == "worker killed by SIGKILL", ep.error.tolist()
    assert (ep.error == "").sum() == 7
    assert "episode failed" in run.stderr.read()


def test_a_stopped_worker_ends_its_job_after_the_timeout_and_the_run_finishes(reference, tmp_path):
    """SIGSTOP: the worker neither dies nor answers; its silent heartbeat ends its job, which is retried."""
    out = tmp_path / "out"
    run = subprocess.Popen([EXE, *ARGS, "--out", str(out), "--job-timeout", "10", "--retries", "1"],
                           stderr=subprocess.PIPE, text=True)
    scratch, results = tmp_path / "out.partial" / "scratch", tmp_path / "out.partial" / "results"
    _wait_for(lambda: _children(run.pid) and any((d / "tripinfo.xml").exists() and not (
        results / f"{d.name}.json").exists() for d in scratch.glob("*")))
    stopped = _children(run.pid)[0]
    os.kill(stopped, signal.SIGSTOP)
    assert run.wait(600) == 0, run.stderr.read()[-2000:]
    assert not Path(f"/proc/{stopped}").exists()  # killed and reaped
    for name in RESULTS:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


def _readme_example() -> str:
    text = README.read_text()
    return re.search(r"\*\*From Python, in a notebook\.\*\*.*?```python\n(.*?)```", text, re.S).group(1)


def test_the_readme_example_runs_as_a_script_without_main_guard_beside_an_analysis_module(tmp_path):
    """The folder's own ``analysis.py`` comes first on the script's path and must shadow nothing."""
    (tmp_path / "example.py").write_text(_readme_example())
    (tmp_path / "analysis.py").write_text("raise ImportError('the folder analysis.py was imported')\n")
    done = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert len(pd.read_csv(tmp_path / "runs" / "mine" / "episodes.csv")) == 4


def test_the_readme_example_runs_as_a_notebook_cell(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(_readme_example(), "<cell>", "exec"), {"__name__": "__main__"})  # what a kernel does
    assert len(pd.read_csv(tmp_path / "runs" / "mine" / "episodes.csv")) == 4


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_training_stopped_by_a_signal_to_it_alone_leaves_no_rollout_worker(tmp_path, sig):
    """A process manager may signal the main process only; its rollout workers must not outlive it."""
    train = subprocess.Popen([EXE, "train", "district10", "--in-sumo", "--episodes", "400", "--workers", "2",
                              "--quiet", "--out", str(tmp_path / "p.npz")], stderr=subprocess.DEVNULL,
                             start_new_session=True)

    def rollout_workers() -> list[int]:
        try:
            kids = Path(f"/proc/{train.pid}/task/{train.pid}/children").read_text().split()
            return [int(k) for k in kids if b"_child" in Path(f"/proc/{k}/cmdline").read_bytes()]
        except OSError:
            return []

    _wait_for(lambda: len(rollout_workers()) == 2)
    workers = rollout_workers()
    time.sleep(2)  # into the rollouts
    os.kill(train.pid, sig)
    train.wait(30)

    def alive(p: int) -> bool:
        try:
            return "Z" not in Path(f"/proc/{p}/stat").read_text().split()[2]
        except OSError:
            return False

    _wait_for(lambda: not any(alive(p) for p in workers), timeout=15)
    assert not (tmp_path / "p.npz").exists()
