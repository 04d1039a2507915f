"""The output contract: refuse before compute, replace only what this tool wrote, normal permissions."""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.policy_file import save_policy
from pgmarl_sumo.core.qtable import QConfig, QTable
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.runs.outputs import (
    OutputError,
    atomic_dir,
    check_output,
    lock_file,
    manifest_of,
    output_lock,
)


def ours(path: Path) -> Path:
    path.mkdir(parents=True)
    (path / "manifest.json").write_text(json.dumps(manifest_of("paper")))
    (path / "eval.csv").write_text("x\n")
    return path


def tool_field_only(path: Path) -> Path:
    """A user's folder whose manifest names the tool and nothing else this tool writes."""
    path.mkdir(parents=True)
    (path / "manifest.json").write_text(json.dumps({"tool": "pgmarl-sumo"}))
    (path / "notes.txt").write_text("keep me\n")
    return path


def foreign(path: Path) -> Path:
    path.mkdir(parents=True)
    (path / "notes.txt").write_text("keep me\n")
    return path


@pytest.mark.parametrize(("make", "overwrite", "needle"), [
    (foreign, False, "exists and is not empty"),
    (foreign, True, "not written by pgmarl-sumo"),
    (tool_field_only, True, "not written by pgmarl-sumo"),
    (ours, False, "exists and is not empty"),
    (lambda p: (p.write_text("x"), p)[1], False, "not a folder"),
    (lambda p: (p.write_text("x"), p)[1], True, "not a folder"),
    (lambda p: ((p.parent / "file").write_text("x"), p.parent / "file" / "out")[1], False, "is not a folder"),
])
def test_refused_folders(tmp_path, make, overwrite, needle):
    out = make(tmp_path / "out")
    with pytest.raises(OutputError, match=needle):
        check_output(out, overwrite=overwrite)


def test_accepted_folders(tmp_path):
    assert check_output(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    (tmp_path / "empty").mkdir()
    check_output(tmp_path / "empty")
    check_output(ours(tmp_path / "mine"), overwrite=True)


@pytest.mark.parametrize("out", ["", ".", "..", "CWD", "CWD/.."])
def test_the_working_directory_and_its_ancestors_are_never_outputs(tmp_path, monkeypatch, out):
    work = ours(tmp_path / "a" / "b")
    monkeypatch.chdir(work)
    with pytest.raises(OutputError, match="empty path|working directory"):
        check_output(out.replace("CWD", str(work)), overwrite=True)


@pytest.mark.parametrize("kind", ["dir", "file"])
def test_a_symlink_loop_is_one_line(tmp_path, kind):
    (tmp_path / "loop").symlink_to("loop")
    for out in (tmp_path / "loop", tmp_path / "loop" / "below"):
        with pytest.raises(OutputError, match="cannot be resolved.*[Ss]ymlink loop|too many levels"):
            check_output(out, kind=kind)


def test_file_outputs(tmp_path):
    policy = tmp_path / "p.npz"
    save_policy(policy, QTable.zeros(2, QConfig()), RewardConfig(), "grid")
    with pytest.raises(OutputError, match="exists"):
        check_output(policy, kind="file")
    check_output(policy, kind="file", overwrite=True)
    other = tmp_path / "notes.txt"
    other.write_text("keep")
    with pytest.raises(OutputError, match="not a policy file"):
        check_output(other, kind="file", overwrite=True)
    np.savez(other.with_suffix(".npz"), q=np.zeros(1), meta=np.array("{}"))  # npz members, no policy
    with pytest.raises(OutputError, match="not a policy file"):
        check_output(other.with_suffix(".npz"), kind="file", overwrite=True)
    with pytest.raises(OutputError, match="is a folder"):
        check_output(tmp_path, kind="file", overwrite=True)


@pytest.mark.parametrize("command", [
    ["paper", "--episodes", "5", "--tests", "1"],
    ["train", "--grid", "--episodes", "5"],
    ["ablate", "--seeds", "1", "--episodes", "5", "--tests", "1", "--variants", "paper"],
    ["run", "--episodes", "1", "--strategies", "greedy"],
])
def test_every_command_refuses_a_foreign_folder_before_compute(tmp_path, capsys, command):
    out = foreign(tmp_path / "out")
    assert main([*command, "--out", str(out), "--overwrite", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "not written by pgmarl-sumo" in err or "is a folder" in err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_overwrite_replaces_a_folder_of_ours_and_every_command_writes_the_manifest(tmp_path):
    out = tmp_path / "paper"
    args = ["paper", "--episodes", "2", "--tests", "1", "--out", str(out), "--quiet"]
    assert main(args) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["tool"] == "pgmarl-sumo" and manifest["command"] == "paper"
    (out / "eval.csv").write_text("stale\n")
    assert main([*args, "--overwrite"]) == 0
    assert (out / "eval.csv").read_text() != "stale\n"
    out = tmp_path / "ablate"
    assert main(["ablate", "--seeds", "1", "--episodes", "5", "--tests", "1", "--variants", "paper",
                 "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "manifest.json").read_text())["command"] == "ablate"


def test_files_and_folders_get_the_umask_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic_dir(tmp_path / "out", manifest_of("test")) as tmp:
            (tmp / "a.csv").write_text("x")
        assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755
        assert stat.S_IMODE((tmp_path / "out" / "manifest.json").stat().st_mode) == 0o644
        assert main(["train", "--grid", "--episodes", "5", "--out", str(tmp_path / "p.npz"), "--quiet"]) == 0
        assert stat.S_IMODE((tmp_path / "p.npz").stat().st_mode) == 0o644
    finally:
        os.umask(old)


@contextmanager
def tmpfs(path: Path, options: str):
    path.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.decode().strip() or 'mount failed'})")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=True)


def test_a_full_disk_is_refused_before_compute(tmp_path, capsys):
    with tmpfs(tmp_path / "small", "size=1m") as small:
        assert main(["paper", "--episodes", "5", "--tests", "1", "--out", str(small / "out"), "--quiet"]) == 2
        assert "MiB free" in capsys.readouterr().err
        assert list(small.iterdir()) == []


def test_a_disk_that_fills_while_writing_leaves_nothing_behind(tmp_path):
    with tmpfs(tmp_path / "small", "size=1m") as small:
        (small / "out").mkdir()
        with pytest.raises(OSError), atomic_dir(small / "out", manifest_of("test")) as tmp:
            (tmp / "big.bin").write_bytes(b"\0" * 2**21)
        assert [p.name for p in small.iterdir()] == ["out"] and list((small / "out").iterdir()) == []


def test_a_read_only_location_is_refused_before_compute(tmp_path, capsys):
    with tmpfs(tmp_path / "ro", "ro,size=1m") as ro:
        assert main(["train", "--grid", "--episodes", "5", "--out", str(ro / "p.npz"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert "cannot write" in err and "Read-only" in err


@pytest.mark.parametrize("command", [["paper", "--episodes", "2", "--tests", "1"], ["run"],
                                     ["train", "--grid"], ["ablate", "--seeds", "1", "--tests", "1"]])
@pytest.mark.parametrize("out", ["", ".", "CWD"])
def test_no_command_writes_into_the_working_directory(tmp_path, monkeypatch, capsys, command, out):
    monkeypatch.chdir(tmp_path)
    assert main([*command, "--out", out.replace("CWD", str(tmp_path)), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert ("empty path" if out == "" else "working directory") in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["a.json", "KEY.frame.parquet", "policy.npz"])
def test_the_temporary_sibling_of_an_atomic_write_is_told_apart(tmp_path, name):
    from pgmarl_sumo.core.files import is_temporary_sibling, write_bytes_atomic

    seen = []
    write_bytes_atomic(tmp_path / name, writer=lambda tmp: seen.append(tmp.name) or tmp.write_bytes(b"x"))
    assert is_temporary_sibling(seen[0]) and not is_temporary_sibling(name)
    assert not is_temporary_sibling(".notes") and not is_temporary_sibling(f".{name}")


HOLD = """
import sys, time
from pgmarl_sumo.runs.outputs import output_lock
with output_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


@contextmanager
def held_by_another_process(out: Path):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        yield proc.pid
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("command", [
    ["paper", "--episodes", "5", "--tests", "1"],
    ["train", "--grid", "--episodes", "5"],
    ["run", "--episodes", "1", "--strategies", "greedy"],
])
def test_a_second_run_into_a_busy_out_is_refused_at_once_naming_the_holder(tmp_path, capsys, command):
    out = tmp_path / "out"
    with held_by_another_process(out) as pid:
        start = time.monotonic()
        assert main([*command, "--out", str(out), "--quiet"]) == 2
        assert time.monotonic() - start < 5  # before any pre-flight, training or episode
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"in use by another run (pid {pid}" in err
        assert not out.exists() and not (tmp_path / "out.partial").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock"]  # the holder was killed: stale
    assert main(["train", "--grid", "--episodes", "5", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # the stale lock went with the run


def test_the_lock_is_released_by_the_kernel_when_its_holder_dies(tmp_path):
    out = tmp_path / "out"
    with held_by_another_process(out):
        with pytest.raises(OutputError, match="in use"):
            with output_lock(out):
                pass
    with output_lock(out), output_lock(out):  # nested claims of one process are one claim
        assert lock_file(out).read_text() == f"pgmarl-sumo pid {os.getpid()}\n"
    assert not lock_file(out).exists()


def test_a_refused_input_leaves_no_lock_and_no_folder(tmp_path, capsys):
    out = tmp_path / "new" / "deeper" / "out"
    assert main(["run", "--fleet", "0", "--out", str(out), "--quiet"]) == 2
    assert "--fleet: must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_the_owner_removes_what_a_killed_final_write_left(tmp_path):
    out = tmp_path / "out"
    with atomic_dir(out, manifest_of("paper")) as tmp:
        (tmp / "eval.csv").write_text("x\n")
    left = [tmp_path / ".out.k2j4x7qz", tmp_path / ".out.9xq2p0ab.old", tmp_path / ".out.abcdefgh"]
    for folder in left[:2]:
        shutil.copytree(out, folder)  # a final write killed before its swap, or during its clean-up
    left[2].mkdir()  # killed before its manifest was written
    (tmp_path / ".out.notes").mkdir()  # not a name atomic_dir gives
    (tmp_path / ".out.zzzzzzzz").mkdir()
    (tmp_path / ".out.zzzzzzzz" / "thesis.tex").write_text("mine")  # that name, but not ours
    with output_lock(out):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.notes", ".out.zzzzzzzz", "out"]


def test_a_full_disk_names_the_output_it_was_writing(tmp_path, capsys, monkeypatch):
    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)
    out = tmp_path / "paper"
    assert main(["paper", "--episodes", "2", "--tests", "1", "--out", str(out), "--quiet"]) == 1
    assert capsys.readouterr().err.strip() == f"pgmarl-sumo: error: {out}: No space left on device"
    assert sorted(p.name for p in tmp_path.iterdir()) == []
