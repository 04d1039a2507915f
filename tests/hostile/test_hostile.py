"""The hostile-input battery, kept: each bad and minor case a user or an attacker found, as a regression.

A refused case ends with one line on stderr and exit 2, and leaves the folder it ran in exactly as it was
(no output, no ``OUT.partial``, no lock file); the others behave correctly. The CLI runs in this process;
SUMO runs only where a case is refused after the scenario's pre-flight (cached within the process), and
no case simulates an episode.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import sumolib

from pgmarl_sumo.cli.main import _join_dash_values, build_parser, main
from pgmarl_sumo.core import heartbeat
from pgmarl_sumo.core.closures import ClosureSchedule, ScheduleCursor, read_csv
from pgmarl_sumo.runs.executor import open_work, run_jobs, save_result
from pgmarl_sumo.runs.outputs import atomic_dir, manifest_of, output_lock
from pgmarl_sumo.runs.sumo_run import fingerprint
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo_nets import scenario_path

RUN = ["run", "--strategies", "hungarian-bfs", "--episodes", "1", "--horizon", "300", "--fleet", "2",
       "--tasks", "2", "--workers", "1", "--quiet"]
NET = scenario_path().with_suffix("").with_suffix(".net.xml")
EDGES = sorted(e.getID() for e in sumolib.net.readNet(str(NET)).getEdges(withInternal=False))


def snapshot(folder: Path) -> dict[str, object]:
    """Every entry below ``folder``: a file's bytes, a link's target, or what else it is."""
    out: dict[str, object] = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_symlink():
            out[rel] = ("link", os.readlink(path))
        elif path.is_file():
            out[rel] = path.read_bytes()
        else:
            out[rel] = stat.S_IFMT(path.lstat().st_mode)
    return out


def _zero(folder: Path, name: str) -> str:
    (folder / name).symlink_to("/dev/zero")
    return name


def _all_closed(folder: Path, suffix: str) -> str:
    if suffix == ".csv":
        (folder / "all.csv").write_text("target,begin_s,end_s\n" + "".join(f"{e},0,\n" for e in EDGES))
    else:
        closing = "".join(f'<closingReroute id="{e}"/>' for e in EDGES)
        rerouter = f'<rerouter id="r" edges="{EDGES[0]}"><interval begin="0" end="1e9">{closing}</interval>'
        (folder / "all.xml").write_text(f"<additional>{rerouter}</rerouter></additional>")
    return f"all{suffix}"


def _policy_claiming(folder: Path, shape: tuple[int, ...]) -> str:
    """A policy file whose q.npy header claims ``shape`` and holds 64 bytes."""
    import io
    import zipfile

    header, meta = io.BytesIO(), io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    np.save(meta, np.array(json.dumps({"format_version": 1})))
    with zipfile.ZipFile(folder / "huge.npz", "w") as z:
        z.writestr("q.npy", header.getvalue() + b"\0" * 64)
        z.writestr("meta.npy", meta.getvalue())
    return "huge.npz"


def _run_folder(folder: Path) -> Path:
    """A run folder as ``run`` writes it (manifest of ours, records), for ``replay``."""
    out = folder / "done"
    with atomic_dir(out, manifest_of("run", config={"scenario": str(scenario_path())})) as tmp:
        pd.DataFrame({"strategy": ["greedy"], "episode": [0], "error": [""]}).to_csv(tmp / "episodes.csv",
                                                                                     index=False)
        pd.DataFrame({"task_id": ["t0"], "edge": [EDGES[0]], "pos": [5.0], "vehicle": ["v0"],
                      "done_at_s": [1.0], "status": ["done"], "strategy": ["greedy"], "episode": [0]}
                     ).to_csv(tmp / "tasks.csv", index=False)
        pd.DataFrame({"time_s": [0.0, 1.0], "vehicle": ["v0", "v0"], "edge": [EDGES[0]] * 2,
                      "pos": [1.0, 5.0], "x": [0.0, 1.0], "y": [0.0, 0.0], "speed": [1.0, 1.0],
                      "strategy": ["greedy"] * 2, "episode": [0, 0]}).to_parquet(tmp / "trajectories.parquet",
                                                                                index=False)
        pd.DataFrame(columns=["target", "begin_s", "end_s", "source"]).to_csv(tmp / "closures.csv",
                                                                              index=False)
    return out


def _resumed_by_another(folder: Path) -> None:
    """OUT.partial of an interrupted run with 2 vehicles: a finished episode and a trained policy."""
    cfg = RunConfig(strategies=("hungarian-bfs",), episodes=1, horizon_s=300, fleet=2, tasks=2, workers=1)
    work = open_work(folder / "out.partial", resume=False, fingerprint=fingerprint(cfg))
    save_result(work / "results", "hungarian-bfs-0-0123456789abcdef", {"makespan_s": 120.0,
                                                                      "frame": pd.DataFrame({"a": [1]})})


def _truncated_replay(folder: Path) -> None:
    out = _run_folder(folder)
    (out / "trajectories.parquet").write_bytes((out / "trajectories.parquet").read_bytes()[:30])


def _tool_field_only(folder: Path) -> None:
    (folder / "out").mkdir()
    (folder / "out" / "manifest.json").write_text(json.dumps({"tool": "pgmarl-sumo"}))
    (folder / "out" / "thesis.tex").write_text("the user's own")


@dataclass(frozen=True)
class Case:
    """A hostile input: how to prepare it in the case's folder, the command line, what the line says."""

    name: str
    argv: list[str]
    needle: str
    prepare: Callable[[Path], object] = lambda folder: None


OUTPUTS = "the runner writes SUMO's outputs itself"
OWNED = {"--seed": "the runner sets it; use --seed", "--begin": "the runner sets it; use --begin",
         "--end": "the runner sets it; use --horizon", "--scale": "the runner sets it; use --demand",
         "--fcd-output": OUTPUTS, "--output-prefix": OUTPUTS, "--save-configuration": OUTPUTS,
         "-c": "the runner sets it; use the SCENARIO argument"}
ZERO = [("a tasks CSV", "tasks.csv", [*RUN, "--tasks-file", "tasks.csv"]),
        ("a closures CSV", "c.csv", [*RUN, "--closures", "c.csv"]),
        ("a closures XML", "c.xml", [*RUN, "--closures", "c.xml"]),
        ("a scenario JSON", "s.json", ["paper", "--scenarios", "s.json"]),
        ("a manifest", "m.json", [*RUN, "--from-manifest", "m.json"]),
        ("a sweep TOML", "s.toml", ["sweep", "s.toml"]),
        ("a vType file", "v.xml", [*RUN, "--vtype-file", "v.xml"]),
        ("a policy file", "p.npz", [*RUN, "--policy", "p.npz"])]
SWEEP = '[axes]\nscenarios = ["district10"]\n'
CELLS = '{"scenarios": [{"map": ["...."], "agents": [[0, 1]], "tasks": [[0, 1]]}]}'


def _replay_over(f: Path) -> None:
    _run_folder(f)
    (f / "notes.gif").write_text("the user's own")


REFUSED = [
    # the 14 causes of the battery
    Case("out is a symlink loop", [*RUN, "--out", "loop"], "--out loop: cannot be resolved",
         lambda f: (f / "loop").symlink_to("loop")),
    Case("a network given as closures", [*RUN, "--closures", str(NET), "--out", "out"],
         "not a rerouter file (root element <net>, expected <additional>)"),
    *(Case(f"every edge closed at t = 0 in {x}", [*RUN, "--closures", f"all{x}", "--out", "out"],
           "no open edge for tasks or depots", lambda f, x=x: _all_closed(f, x)) for x in (".csv", ".xml")),
    Case("an output option in --sumo-args",
         [*RUN, "--sumo-args", "--tripinfo-output notes.txt", "--out", "out"],
         f"--sumo-args: --tripinfo-output: {OUTPUTS}", lambda f: (f / "notes.txt").write_text("the user's")),
    Case("an unbalanced quote in --sumo-args", [*RUN, "--sumo-args", '--seed "1', "--out", "out"],
         "--sumo-args: '--seed \"1': no closing quotation"),
    *(Case(f"--sumo-args {opt}", [*RUN, "--sumo-args", f"{opt} 9", "--out", "out"], f"--sumo-args: {opt}")
      for opt in OWNED),
    Case("a sweep's sumo_args naming --end", ["sweep", "s.toml", "--out", "out"],
         f"options.sumo_args: --end: {OWNED['--end']}",
         lambda f: (f / "s.toml").write_text(SWEEP + '[options]\nsumo_args = "--end 9"\n')),
    Case("a deeply nested --from-manifest", [*RUN, "--from-manifest", "deep.json", "--out", "out"],
         "nested deeper than", lambda f: (f / "deep.json").write_text("[" * 100_000 + "]" * 100_000)),
    Case("--resume by another configuration", [*RUN, "--fleet", "3", "--resume", "--out", "out"],
         "holds the finished jobs of another configuration (it differs in fleet)", _resumed_by_another),
    Case("replay --out a file it did not write",
         ["replay", "done", "--strategy", "greedy", "--out", "notes.gif"],
         "--out notes.gif: exists (--overwrite replaces a replay", _replay_over),
    Case("replay --overwrite a file it did not write",
         ["replay", "done", "--strategy", "greedy", "--out", "notes.gif", "--overwrite"],
         "--out notes.gif: not a replay in a run folder of ours", _replay_over),
    Case("replay of a truncated trajectories.parquet", ["replay", "done", "--strategy", "greedy"],
         "trajectories.parquet: damaged or not a record file", _truncated_replay),
    Case("a sweep with seeds = 100000000", ["sweep", "s.toml", "--out", "out"],
         "axes.seeds: a count must be 1 to 1000, got 100000000",
         lambda f: (f / "s.toml").write_text(SWEEP + "seeds = 100000000\n")),
    *(Case(f"{what} that is /dev/zero", [*argv, "--out", "out"], "over the", lambda f, n=name: _zero(f, n))
      for what, name, argv in ZERO),
    # the minor ones
    Case("a bad --policy leaves no OUT.partial", [*RUN, "--policy", "bad.npz", "--out", "out"],
         "not a pgmarl-sumo policy file", lambda f: (f / "bad.npz").write_bytes(b"PK\x03\x04 cut short")),
    Case("a q.npy header claiming 536 GiB", [*RUN, "--policy", "huge.npz", "--out", "out"],
         "q.npy: its header claims 576000000000 bytes",
         lambda f: _policy_claiming(f, (1000, 144, 5, 100_000))),
    Case("--overwrite of a folder whose manifest names only the tool",
         ["paper", "--out", "out", "--overwrite"],
         "--out out: not written by pgmarl-sumo", _tool_field_only),
    Case("a scenario's cell error in plain numbers", ["paper", "--scenarios", "s.json", "--out", "out"],
         "tasks[0]: cell (0, 1) duplicates agents[0]", lambda f: (f / "s.json").write_text(CELLS)),
    Case("--max-steps in the user's words", ["paper", "--max-steps", "0", "--out", "out"],
         "--max-steps: must be at least 1, got 0"),
    Case("--sumo-args --seed as one token", [*RUN, "--sumo-args", "--seed", "--out", "out"],
         "--sumo-args: --seed: the runner sets it; use --seed"),
    Case("ablate --variants ,", ["ablate", "--variants", ",", "--out", "out"],
         "--variants: names no variant"),
    Case("train district10 --grid", ["train", "district10", "--grid", "--out", "p.npz"],
         "--grid: trains on the paper's grid, which 'district10' is not"),
    Case("--job-timeout 0", [*RUN, "--job-timeout", "0", "--out", "out"], "--job-timeout: must be a number"),
]


@pytest.mark.parametrize("case", REFUSED, ids=[c.name for c in REFUSED])
def test_refused_in_one_line_exit_2_and_nothing_written(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    case.prepare(tmp_path)
    before = snapshot(tmp_path)
    start = time.monotonic()
    assert main(case.argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and case.needle in err, err
    assert snapshot(tmp_path) == before  # no output, no OUT.partial, no lock; the inputs untouched
    assert time.monotonic() - start < 60


HOLD = """
import sys, time
from pgmarl_sumo.runs.outputs import output_lock
with output_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(120)
"""


def test_a_second_run_into_a_busy_out_is_refused_at_once(tmp_path, capsys, monkeypatch):
    """Two runs started together into one --out: the second learns of the first before any compute."""
    monkeypatch.chdir(tmp_path)
    first = subprocess.Popen([sys.executable, "-c", HOLD, "out"], stdout=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline().strip() == "held"
        before = snapshot(tmp_path)
        start = time.monotonic()
        assert main([*RUN, "--out", "out"]) == 2
        assert time.monotonic() - start < 5
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--out out: in use by another run (pid {first.pid}" in err
        assert snapshot(tmp_path) == before
    finally:
        first.kill()
        first.wait()


def test_sumo_args_given_as_one_token_reach_the_runner():
    args = build_parser().parse_args(_join_dash_values(["run", "--sumo-args", "--no-internal-links"]))
    assert args.sumo_args == "--no-internal-links"


def test_a_schedule_of_100k_closures_is_read_and_followed_in_linear_time(tmp_path):
    """The 2 MiB limit admits about 110,000 rows; reading, resolving and following them through an
    episode's steps stays a matter of seconds, with the schedule's own masks at the end."""
    from pgmarl_sumo.sumo.adapter import load_network

    rng = np.random.default_rng(0)
    begin = rng.uniform(0, 290, 100_000)
    path = tmp_path / "c.csv"
    path.write_text("target,begin_s,end_s\n" + "".join(
        f"{EDGES[i]},{b:.2f},{b + d:.2f}\n" for i, b, d in zip(rng.integers(0, len(EDGES), 100_000), begin,
                                                              rng.uniform(1, 20, 100_000), strict=True)))
    network = load_network(scenario_path())
    start = time.perf_counter()
    schedule = ClosureSchedule(tuple(read_csv(path)))
    cursor = ScheduleCursor(schedule.resolve(network))
    for t in range(300):  # one advance per simulated second, as an episode
        cursor.advance(float(t))
    assert time.perf_counter() - start < 60
    np.testing.assert_array_equal(cursor.mask, schedule.closed_mask(network, 299.0))


def _slow_job(job: tuple[str, float]) -> dict:
    Path(job[0]).write_text(str(os.getpid()))
    end = time.monotonic() + job[1]
    while time.monotonic() < end:
        heartbeat.beat()
        time.sleep(0.05)
    return {"ok": 1}


def test_a_stopped_worker_ends_its_job_after_the_timeout_and_the_run_finishes(tmp_path):
    pid = tmp_path / "stopped.pid"

    def stop() -> None:
        while not pid.exists():
            time.sleep(0.05)
        time.sleep(0.2)
        os.kill(int(pid.read_text()), 19)  # SIGSTOP

    stopper = threading.Thread(target=stop)
    stopper.start()
    out = run_jobs(_slow_job, [(str(pid), 60.0), (str(tmp_path / "b"), 0.2)], ["stopped", "b"],
                   open_work(tmp_path / "w", resume=False), workers=2, job_timeout=4.0)
    print("OUT", out, flush=True)
    stopper.join()
    assert out == [{"error": "no progress for 4 s (the job timeout): worker killed"}, {"ok": 1}]


def test_damaged_results_are_computed_again(tmp_path, capsys):
    work = open_work(tmp_path / "w", resume=False)
    save_result(work / "results", "a", {"ok": 1, "frame": pd.DataFrame({"x": [1]})})
    frame = next((work / "results").glob("a.*.parquet"))
    frame.write_bytes(frame.read_bytes()[:10])
    out = run_jobs(_slow_job, [(str(tmp_path / "a.pid"), 0.0)], ["a"], open_work(work, resume=True))
    assert out == [{"ok": 1}] and "a.json: damaged result, computed again" in capsys.readouterr().err


def test_a_killed_final_write_is_cleaned_by_the_next_run_into_its_location(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with atomic_dir(tmp_path / ".out.k2j4x7qz", manifest_of("paper")):  # a folder's, killed before its swap
        pass
    (tmp_path / ".p.npz.x7c2v9qa.npz").write_bytes(b"a policy's, killed before its rename")
    assert main(["train", "--grid", "--episodes", "5", "--out", "p.npz", "--quiet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.k2j4x7qz", "p.npz"]  # another location's
    with output_lock(tmp_path / "out"):  # what every command writing out takes first
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.npz"]


def test_a_full_disk_names_the_path(tmp_path, capsys, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    out = tmp_path / "p.npz"
    assert main(["train", "--grid", "--episodes", "5", "--out", str(out), "--quiet"]) == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last == f"pgmarl-sumo: error: {out}: No space left on device"
    assert list(tmp_path.iterdir()) == []
