"""The job executor: results persisted per job, dead workers reported or retried, resume, signals.

A worker is an interpreter of its own (about a second to start), so most of these are marked slow.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from pgmarl_sumo.core import heartbeat
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.jobkeys import scratch_dir
from pgmarl_sumo.runs import executor
from pgmarl_sumo.runs.executor import WorkMismatch, finished, load_result, open_work, run_jobs, save_result

HERE = Path(__file__).parent


def toy_job(job: tuple[str, float, str]) -> dict:
    """``(name, sleep_s, log)``: logs its name and pid, may sleep, kill itself or raise, returns a frame."""
    name, sleep_s, log = job
    with open(log, "a") as fh:
        fh.write(f"{name} {os.getpid()}\n")
    if name.startswith("die") and not (name.endswith("once") and Path(log + name).exists()):
        Path(log + name).touch()
        if name.endswith("loud"):
            print("dying", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    if name.startswith("raise"):
        raise ValueError(name)
    time.sleep(sleep_s)
    return {"name": name, "value": len(name), "frame": pd.DataFrame({"i": range(len(name))})}


def beating_job(job: tuple[str, float]) -> dict:
    """``(pid_file, seconds)``: writes its pid, then works for ``seconds`` beating as it goes."""
    Path(job[0]).write_text(str(os.getpid()))
    end = time.monotonic() + job[1]
    while time.monotonic() < end:
        heartbeat.beat()
        time.sleep(0.05)
    return {"pid": os.getpid()}


def scratch_job(job: tuple[str, str]) -> dict:
    """``(work, key)``: writes a file into its scratch folder, as a SUMO episode does, and returns."""
    folder = scratch_dir(Path(job[0]), job[1])
    folder.mkdir(parents=True)
    (folder / "sumo-output.xml").write_text("<x/>")
    return {"key": job[1]}


def threads_job(job: str) -> dict:
    """The thread count the worker's compiled kernels run on."""
    import numba

    return {"key": job, "threads": numba.get_num_threads()}


def runs(log: Path) -> list[str]:
    return [line.split()[0] for line in log.read_text().splitlines()] if log.exists() else []


@pytest.mark.slow
def test_results_come_back_in_order_and_are_persisted_without_pickle(tmp_path):
    log = tmp_path / "log"
    jobs = [(n, 0.0, str(log)) for n in ("a", "bb", "ccc")]
    work = open_work(tmp_path / "w", resume=False)
    out = run_jobs(toy_job, jobs, ["a", "bb", "ccc"], work, workers=2)
    assert [r["name"] for r in out] == ["a", "bb", "ccc"]
    assert [len(r["frame"]) for r in out] == [1, 2, 3]
    assert sorted(p.suffix for p in (work / "results").iterdir()) == [".json"] * 3 + [".parquet"] * 3
    assert load_result(work / "results", "bb")["value"] == 2


def test_resume_removes_the_temporary_file_of_a_save_a_stop_cut_short(tmp_path):
    work = open_work(tmp_path / "w", resume=False)
    save_result(work / "results", "a", {"n": 1})
    stray, fresh = work / "results" / ".b.json.k2j4x7qz.json", work / "results" / ".c.json.9xq2p0ab.json"
    stray.write_text("{")  # a stop landed between write and rename, long ago
    fresh.write_text("{")  # another process's save in flight
    theirs = work / "results" / ".notes"  # not a temporary file of ours, however old
    theirs.write_text("mine")
    for old in (stray, theirs):
        os.utime(old, (time.time() - executor.STRAY_AGE_S - 1,) * 2)
    open_work(work, resume=True)
    assert sorted(p.name for p in (work / "results").iterdir()) == [fresh.name, theirs.name, "a.json"]
    assert load_result(work / "results", "a") == {"n": 1}


def test_frame_names_reach_the_file_system_encoded_and_old_names_still_load(tmp_path):
    frame = pd.DataFrame({"x": [1, 2]})
    save_result(tmp_path, "job-1", {"n": 3, "sumo:fcd.parquet": frame, "a/b": frame})
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "job-1.a%2Fb.parquet", "job-1.json", "job-1.sumo%3Afcd.parquet.parquet"]
    back = load_result(tmp_path, "job-1")
    assert back["n"] == 3 and back["sumo:fcd.parquet"].equals(frame) and back["a/b"].equals(frame)
    (tmp_path / "job-1.sumo%3Afcd.parquet.parquet").rename(tmp_path / "job-1.sumo:fcd.parquet.parquet")
    assert load_result(tmp_path, "job-1")["sumo:fcd.parquet"].equals(frame)  # saved before the encoding


def pids(log: Path) -> dict[str, str]:
    return dict(line.split() for line in log.read_text().splitlines())


def test_a_worker_runs_job_after_job_until_one_fails(tmp_path):
    """One worker takes the jobs in turn (its imports serve them all); a job that raises or kills its
    worker retires it, and the next job starts in a fresh one. A death is told from the dead job's own
    output, not the output of the jobs before it on that worker."""
    log = tmp_path / "log"
    names = ["a", "b", "raise", "c", "d", "die-loud", "e"]
    work = open_work(tmp_path / "w", resume=False)
    out = run_jobs(toy_job, [(n, 0.0, str(log)) for n in names], names, work, workers=1)
    assert [r.get("name") for r in out] == ["a", "b", None, "c", "d", None, "e"]
    assert out[2]["error"] == "ValueError: raise"
    assert out[5]["error"] == "worker killed by SIGKILL (dying)"
    pid = pids(log)
    assert pid["a"] == pid["b"] == pid["raise"] != pid["c"] == pid["d"] == pid["die-loud"] != pid["e"]
    assert sorted(p.name for p in (work / "logs").iterdir()) == ["die-loud.log"]  # kept where it died


def test_a_worker_pool_keeps_its_workers_from_one_run_to_the_next(tmp_path):
    """The stateful-worker mode: the second run's jobs land on the first run's workers (what a job keeps
    at module level serves them); a worker whose job failed is replaced; leaving the pool ends them."""
    from pgmarl_sumo.runs.executor import WorkerPool

    log = tmp_path / "log"
    work = open_work(tmp_path / "w", resume=False)
    with WorkerPool(1) as pool:
        pool.run(toy_job, [("a", 0.0, str(log))], ["a"], work)
        pool.run(toy_job, [("b", 0.0, str(log)), ("raise", 0.0, str(log))], ["b", "raise"], work)
        pool.run(toy_job, [("c", 0.0, str(log))], ["c"], work)
        procs = [w.proc for w in pool._workers]
    pid = pids(log)
    assert pid["a"] == pid["b"] == pid["raise"] != pid["c"]
    assert len(procs) == 1 and procs[0].poll() is not None


@pytest.mark.parametrize("workers", [1, 2, 64])
def test_workers_share_the_cores_among_their_kernels_threads(tmp_path, monkeypatch, workers):
    """Each of ``workers`` workers gets the cores ÷ workers threads (at least one), so a full pool does
    not oversubscribe the machine; a NUMBA_NUM_THREADS the user set is kept."""
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    out = run_jobs(threads_job, ["a", "b"], ["a", "b"], open_work(tmp_path / "w", resume=False),
                   workers=workers)
    assert [r["threads"] for r in out] == [max(1, 4 // workers)] * 2
    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")
    out = run_jobs(threads_job, ["c"], ["c"], open_work(tmp_path / "v", resume=False), workers=workers)
    assert out[0]["threads"] == 3


def test_a_job_runner_serves_a_remote_backend_as_the_local_pool_does(tmp_path, monkeypatch):
    """JobRunner (a Ray actor's unit): job after job in one worker, a fresh one after a failure or a
    death, and no result left in its own folder (the driver saves them); its worker's kernels run on
    one thread, the CPU its actor holds."""
    from pgmarl_sumo.runs.executor import JobRunner

    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)

    log = tmp_path / "log"
    runner = JobRunner()
    target = (toy_job.__module__, toy_job.__qualname__)
    out = {n: runner.run(target, (n, 0.0, str(log)), n) for n in ["a", "raise", "b", "die", "c"]}
    assert out["a"][0]["name"] == "a" and out["a"][1] == ""
    assert out["raise"][0]["error"] == "ValueError: raise"
    assert out["die"] == (None, "worker killed by SIGKILL")
    pid = pids(log)
    assert pid["a"] == pid["raise"] != pid["b"] == pid["die"] != pid["c"]
    assert not list(runner.work.rglob("*.json"))
    threads = runner.run((threads_job.__module__, threads_job.__qualname__), "t", "t")[0]["threads"]
    assert threads == 1
    runner.close()
    assert not runner.work.exists()


def test_a_job_runner_removes_its_folder_before_it_waits_for_its_worker_to_end(tmp_path, monkeypatch):
    """A Ray driver kills actors whose close takes longer than its grace period (a loaded machine
    ending a worker slowly); the folder must be gone by then."""
    from pgmarl_sumo.runs.executor import JobRunner

    runner = JobRunner()
    runner.run((toy_job.__module__, toy_job.__qualname__), ("a", 0.0, str(tmp_path / "log")), "a")
    seen = []
    stop = executor._stop
    monkeypatch.setattr(executor, "_stop", lambda procs: (seen.append(runner.work.exists()), stop(procs)))
    runner.close()
    assert seen == [False]


def test_a_killed_worker_is_reported_and_the_others_are_kept(tmp_path):
    log = tmp_path / "log"
    jobs = [(n, 0.0, str(log)) for n in ("a", "die", "b")]
    out = run_jobs(toy_job, jobs, ["a", "die", "b"], open_work(tmp_path / "w", resume=False), workers=2)
    assert out[1] == {"error": "worker killed by SIGKILL"}
    assert out[0]["name"] == "a" and out[2]["name"] == "b"


def test_a_stop_while_a_finished_worker_is_collected_leaves_no_scratch_folder(tmp_path, monkeypatch):
    """Ctrl-C landing just as the driver collects a finished job's result: the job's scratch folder is
    gone all the same (it once stayed, as the stop came before its removal)."""
    load = executor.load_result

    def load_then_stop(folder, key):
        result = load(folder, key)
        if result is not None:  # the driver collecting the finished job (at the start it has none)
            raise KeyboardInterrupt
        return result

    monkeypatch.setattr(executor, "load_result", load_then_stop)
    work = open_work(tmp_path / "w", resume=False)
    with pytest.raises(KeyboardInterrupt):
        run_jobs(scratch_job, [(str(work), "a")], ["a"], work)
    assert load(work / "results", "a") == {"key": "a"}
    assert not list((work / "scratch").glob("*"))


@pytest.mark.slow
def test_a_stop_while_a_ray_result_is_collected_leaves_no_scratch_folder(tmp_path, monkeypatch, local_ray):
    from pgmarl_sumo.runs.ray_executor import ray_backend

    get = local_ray.get

    def get_then_stop(ref):
        get(ref)
        raise KeyboardInterrupt

    monkeypatch.setattr(local_ray, "get", get_then_stop)
    work = open_work(tmp_path / "w", resume=False)
    with pytest.raises(KeyboardInterrupt):
        run_jobs(scratch_job, [(str(work), "a")], ["a"], work, backend=ray_backend())
    assert (work / "scratch").exists() and not list((work / "scratch").glob("*"))
    assert not (work / "runners").exists()  # the killed actor's own folder too


@pytest.mark.slow
@pytest.mark.parametrize(("retries", "name", "ok", "attempts"), [
    (1, "die-once", True, 2), (0, "die-once", False, 1), (2, "die", False, 3),
])
def test_retries(tmp_path, retries, name, ok, attempts):
    log = tmp_path / "log"
    out = run_jobs(toy_job, [(name, 0.0, str(log))], [name], open_work(tmp_path / "w", resume=False),
                   retries=retries)
    assert ("error" not in out[0]) is ok
    assert runs(log) == [name] * attempts


@pytest.mark.slow
def test_resume_runs_only_the_missing_jobs(tmp_path):
    log = tmp_path / "log"
    names = ["a", "b", "c", "d"]
    jobs = [(n, 0.0, str(log)) for n in names]
    run_jobs(toy_job, jobs, names, open_work(tmp_path / "w", resume=False), workers=2)
    assert sorted(runs(log)) == names
    with pytest.raises(InputError, match="--resume"):
        open_work(tmp_path / "w", resume=False)
    (tmp_path / "w" / "results" / "c.json").unlink()
    out = run_jobs(toy_job, jobs, names, open_work(tmp_path / "w", resume=True), workers=2)
    assert sorted(runs(log)) == sorted(names + ["c"])
    assert [r["name"] for r in out] == names


SCRIPT = """
import sys
sys.path.insert(0, {here!r})
from pgmarl_sumo.cli.main import Terminated, _on_sigterm
from pgmarl_sumo.runs.executor import open_work, run_jobs
from test_executor import toy_job
import signal
signal.signal(signal.SIGTERM, _on_sigterm)
names = ["a", "b", "slow1", "slow2"]
jobs = [(n, {sleep} if n.startswith("slow") else 0.0, {log!r}) for n in names]
try:
    run_jobs(toy_job, jobs, names, open_work({work!r}, resume=True), workers=4)
except Terminated:
    sys.exit(143)
"""


def _script(tmp_path: Path, sleep: float) -> list[str]:
    code = SCRIPT.format(here=str(HERE), sleep=sleep, log=str(tmp_path / "log"), work=str(tmp_path / "w"))
    return [sys.executable, "-c", code]


def _wait_for(cond, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:  # a zombie is not running
        return fh.read().split()[2] != "Z"


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_stopping_the_parent_stops_the_workers_and_resume_recomputes_only_the_rest(tmp_path, sig):
    log = tmp_path / "log"
    parent = subprocess.Popen(_script(tmp_path, 60), stderr=subprocess.PIPE)
    results = tmp_path / "w" / "results"
    _wait_for(lambda: (results / "a.json").exists() and (results / "b.json").exists() and len(runs(log)) == 4)
    workers = [int(line.split()[1]) for line in log.read_text().splitlines() if line.startswith("slow")]
    parent.send_signal(sig)
    assert parent.wait(30) == (143 if sig == signal.SIGTERM else -signal.SIGKILL)
    assert b"Traceback" not in parent.stderr.read()
    _wait_for(lambda: not any(_alive(p) for p in workers), timeout=10)
    assert sorted(p.name for p in results.glob("*.json")) == ["a.json", "b.json"]
    assert not list((tmp_path / "w").glob("scratch/*"))
    done = subprocess.run(_script(tmp_path, 0), capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    assert sorted(runs(log)) == ["a", "b", "slow1", "slow1", "slow2", "slow2"]


@pytest.mark.slow
def test_a_script_without_main_guard_runs_once(tmp_path):
    log = tmp_path / "log"
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from pathlib import Path
        from pgmarl_sumo.runs.executor import open_work, run_jobs
        from test_executor import toy_job
        out = run_jobs(toy_job, [("a", 0.0, {str(log)!r}), ("b", 0.0, {str(log)!r})], ["a", "b"],
                       open_work(Path({str(tmp_path / "w")!r}), resume=False), workers=2)
        print(len(out))
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "2", done.stderr
    assert sorted(runs(log)) == ["a", "b"]


@pytest.mark.slow
def test_a_spawned_child_re_importing_an_unguarded_caller_stops_with_one_line(tmp_path):
    script = tmp_path / "unguarded_spawn.py"
    script.write_text(textwrap.dedent(f"""
        import multiprocessing as mp
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from pathlib import Path
        from pgmarl_sumo.runs.executor import open_work, run_jobs
        from test_executor import toy_job
        run_jobs(toy_job, [("a", 0.0, {str(tmp_path / "log")!r})], ["a"],
                 open_work(Path({str(tmp_path / "w")!r}), resume=True))
        p = mp.get_context("spawn").Process(target=print)
        p.start()
        p.join()
        print("child exit code", p.exitcode)
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert "child exit code 1" in done.stdout
    assert done.stderr.strip().splitlines() == [
        'pgmarl-sumo: called while a spawned process re-imports its parent\'s main module; put the '
        'calling code under `if __name__ == "__main__":`']


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_resume_by_another_configuration_is_refused_and_the_folder_left_as_it_was(tmp_path):
    work = open_work(tmp_path / "w", resume=False, fingerprint={"fleet": "a1", "seed": "b1", "q.alpha": "c"})
    save_result(work / "results", "greedy-0-k", {"n": 1})
    before = _tree(work)
    for other, differ in (({"fleet": "a2", "seed": "b1", "q.alpha": "c"}, "fleet"),
                          ({"fleet": "a1", "seed": "b2"}, "q.alpha, seed")):
        with pytest.raises(WorkMismatch, match=f"another configuration \\(it differs in {differ}\\)"):
            open_work(work, resume=True, fingerprint=other)
        assert _tree(work) == before
    assert open_work(work, resume=True, fingerprint={"fleet": "a1", "seed": "b1", "q.alpha": "c"}) == work
    (work / "work.json").write_text(json.dumps({"tool": "pgmarl-sumo", "kind": "work folder"}))
    with pytest.raises(WorkMismatch, match="which it does not record"):
        open_work(work, resume=True, fingerprint={"fleet": "a1"})


def test_a_trained_policy_alone_is_finished_work_too(tmp_path):
    work = open_work(tmp_path / "w", resume=False, fingerprint={"fleet": "a1"})
    (work / "policy-x.npz").write_bytes(b"trained")
    with pytest.raises(InputError, match="--resume continues it"):
        open_work(work, resume=False, fingerprint={"fleet": "a1"})
    with pytest.raises(WorkMismatch):
        open_work(work, resume=True, fingerprint={"fleet": "a2"})


@pytest.mark.slow
def test_a_damaged_result_is_computed_again_and_said_so(tmp_path, capsys):
    log = tmp_path / "log"
    jobs = [(n, 0.0, str(log)) for n in ("a", "bb")]
    work = open_work(tmp_path / "w", resume=False)
    run_jobs(toy_job, jobs, ["a", "bb"], work)
    frame = work / "results" / "bb.frame.parquet"
    frame.write_bytes(frame.read_bytes()[:20])  # cut short: a disk that filled up, a copy that stopped
    assert finished(work, ["a", "bb"]) == ["a"]
    out = run_jobs(toy_job, jobs, ["a", "bb"], open_work(work, resume=True))
    assert [len(r["frame"]) for r in out] == [1, 2] and runs(log) == ["a", "bb", "bb"]
    assert f"{work / 'results' / 'bb.json'}: damaged result, computed again" in capsys.readouterr().err


@pytest.mark.slow
def test_a_stopped_worker_ends_its_job_after_the_timeout_and_the_others_finish(tmp_path):
    """A SIGSTOPped worker holds no lock and takes no SIGTERM: only its silent heartbeat shows it hung."""
    pid_file = tmp_path / "stopped.pid"

    def stop_it() -> None:
        _wait_for(pid_file.exists)
        os.kill(int(pid_file.read_text()), signal.SIGSTOP)

    import threading

    stopper = threading.Thread(target=stop_it)
    stopper.start()
    jobs = [(str(pid_file), 60.0), (str(tmp_path / "a.pid"), 0.5), (str(tmp_path / "b.pid"), 0.5)]
    start = time.monotonic()
    out = run_jobs(beating_job, jobs, ["stopped", "a", "b"], open_work(tmp_path / "w", resume=False),
                   workers=2, job_timeout=5.0)
    stopper.join()
    assert time.monotonic() - start < 40
    assert out[0] == {"error": "no progress for 5 s (the job timeout): worker killed"}
    assert "error" not in out[1] and "error" not in out[2]
    assert not _alive(int(pid_file.read_text()))


@pytest.mark.slow
def test_a_job_that_beats_outlives_its_timeout(tmp_path):
    work = open_work(tmp_path / "w", resume=False)
    out = run_jobs(beating_job, [(str(tmp_path / "p"), 12.0)], ["long"], work, job_timeout=5.0)
    assert "error" not in out[0]


def test_work_folder_of_someone_else_is_refused(tmp_path):
    (tmp_path / "w").mkdir()
    (tmp_path / "w" / "thesis.tex").write_text("x")
    with pytest.raises(InputError, match="not made by pgmarl-sumo"):
        open_work(tmp_path / "w", resume=True)
    assert json.loads((open_work(tmp_path / "new", resume=False) / "work.json").read_text())["tool"]


@pytest.mark.slow
def test_ablation_seeds_in_worker_processes_give_the_same_records():
    from pgmarl_sumo.runs.ablation import StudyConfig, run_study

    cfg = StudyConfig(variants=("paper", "shield"), references=("greedy",), seeds=2, seed=4, episodes=30,
                      tests=2)
    here, there = run_study(cfg), run_study(cfg, workers=2)
    wall = ["exec_s", "train_s"]
    for a, b in ((here.records, there.records), (here.training, there.training)):
        pd.testing.assert_frame_equal(a.drop(columns=wall, errors="ignore"),
                                      b.drop(columns=wall, errors="ignore"))
    assert sorted(set(here.records.seed)) == [4, 5]


#: the job fields added after results were first saved, keyed only when set
LATER_OPTIONS = ("switch_margin", "objective", "vrp_effort", "vrp_time_limit_s", "value_weight_s", "history",
                 "arrivals", "hotspots")


def test_an_option_added_later_changes_no_key_until_it_is_set():
    """Results saved before an option existed keep their keys; setting it gives new ones."""
    import dataclasses

    from pgmarl_sumo.core.closures import Closure
    from pgmarl_sumo.core.jobkeys import job_key
    from pgmarl_sumo.sumo.job import Job
    from pgmarl_sumo.sumo.tasks import Task

    job = Job(strategy="pgmarl", episode=0, seed=1, sumocfg="a.sumocfg", tasks=(Task("t", "e", 1.0, 2.0),),
              depots=(("e", 0.5),), closures=(Closure("e", 0.0, 9.0),), static_closures=(), horizon_s=60.0)
    before = {k: v for k, v in dataclasses.asdict(job).items() if k not in LATER_OPTIONS}
    assert job_key("x", job) == job_key("x", before)
    assert job_key("x", dataclasses.replace(job, switch_margin=0.2)) != job_key("x", job)
    assert job_key("x", dataclasses.replace(job, objective="completion")) != job_key("x", job)
    assert job_key("x", dataclasses.replace(job, arrivals="poisson:30")) != job_key("x", job)
    assert job_key("x", dataclasses.replace(job, seed=2)) != job_key("x", job)


def test_an_option_whose_default_changed_the_rule_keys_the_new_rule_and_keeps_the_old_keys():
    """``ties``: the results of the solver's pick (the rule before the option) keep their keys; the
    new default ``held`` gets keys of its own, so ``--resume`` never mixes the two rules."""
    import dataclasses

    from pgmarl_sumo.core.jobkeys import job_key
    from pgmarl_sumo.sumo.job import Job
    from pgmarl_sumo.sumo.tasks import Task

    job = Job(strategy="nexthop", episode=0, seed=1, sumocfg="a.sumocfg", tasks=(Task("t", "e", 1.0, 2.0),),
              depots=(("e", 0.5),), closures=(), static_closures=(), horizon_s=60.0)
    assert job.ties == "held"
    old = dataclasses.replace(job, ties="solver")
    before = {k: v for k, v in dataclasses.asdict(old).items() if k not in ("ties", *LATER_OPTIONS)}
    assert job_key("x", old) == job_key("x", before)
    assert job_key("x", job) != job_key("x", old)


def test_a_worker_imports_what_its_parent_imports_whatever_its_working_folder_holds(tmp_path):
    """Run from a folder holding a package of the same name (a source checkout, say), a worker still runs
    the parent's modules; a job whose function cannot be imported fails with the error, not an abort."""
    shadow = tmp_path / "pgmarl_sumo"
    shadow.mkdir()
    (shadow / "__init__.py").write_text("raise ImportError('the working folder was imported')\n")
    driver = tmp_path / "driver" / "driver.py"
    driver.parent.mkdir()
    driver.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from pgmarl_sumo.runs.executor import open_work, run_jobs
        from test_executor import toy_job

        def lost(job):
            return {{}}

        lost.__module__ = "no_such_module_anywhere"
        work = open_work({str(tmp_path / "w")!r}, resume=False)
        out = run_jobs(toy_job, [("a", 0.0, {str(tmp_path / "log")!r})], ["a"], work)
        print(out[0]["name"])
        out = run_jobs(lost, [None], ["lost"], work)
        print(out[0]["error"])
    """))
    run = subprocess.run([sys.executable, str(driver)], capture_output=True, text=True, cwd=tmp_path,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["a", "ModuleNotFoundError: No module named 'no_such_module_anywhere'"]
