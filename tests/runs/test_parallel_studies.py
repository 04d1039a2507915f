"""``paper`` and ``ablate`` on the executor: worker processes and Ray give the records of one process."""

from __future__ import annotations

import pandas as pd
import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.jobkeys import JobFailed
from pgmarl_sumo.runs.ablation import PAPER_SETTING, StudyConfig, run_study, scaled_setting
from pgmarl_sumo.runs.backends import run_all
from pgmarl_sumo.runs.paper import run_paper

#: Columns that hold measured times, not results.
TIMING = ["exec_s", "plan_s", "seconds", "train_s"]

STUDY = StudyConfig(variants=("paper", "next-hop+decay+shield"), seeds=2, episodes=40, tests=3,
                    references=("hungarian-bfs",), test_settings=(PAPER_SETTING, scaled_setting(10)))


def csv_text(frame: pd.DataFrame) -> str:
    """The CSV the frame is written as, timing columns left out."""
    return frame.drop(columns=[c for c in TIMING if c in frame.columns]).to_csv(index=False)


def assert_same_paper(a, b) -> None:
    for name in ("eval", "reference", "trajectories", "train_log", "timing"):
        assert csv_text(getattr(a, name)) == csv_text(getattr(b, name)), name
    assert (a.policy.q == b.policy.q).all()


def assert_same_study(a, b) -> None:
    assert csv_text(a.records) == csv_text(b.records)
    assert csv_text(a.training) == csv_text(b.training)


@pytest.fixture(scope="module")
def one_process_study():
    return run_study(STUDY)


@pytest.mark.slow
def test_paper_with_two_workers_gives_the_records_of_one_process(short_paper_cfg, short_paper_run):
    assert_same_paper(short_paper_run[0], run_paper(short_paper_cfg, progress=False, workers=2))


@pytest.mark.slow
def test_ablate_with_two_workers_gives_the_records_of_one_process(one_process_study):
    parallel = run_study(STUDY, workers=2)
    assert_same_study(one_process_study, parallel)
    assert list(parallel.records["setting"].drop_duplicates()) == [PAPER_SETTING.name, "random-10x10"]


@pytest.mark.slow
def test_paper_and_ablate_on_ray_give_the_records_of_one_process(short_paper_cfg, short_paper_run,
                                                                  one_process_study, local_ray):
    assert_same_paper(short_paper_run[0], run_paper(short_paper_cfg, progress=False, workers=2,
                                                    backend="ray"))
    assert_same_study(one_process_study, run_study(STUDY, workers=2, backend="ray"))


def _fails(job: str) -> dict:
    if job == "bad":
        raise ValueError("no such thing")
    return {"job": job}


def test_a_failing_job_is_named_with_its_error():
    with pytest.raises(JobFailed, match=r"^job-1: ValueError: no such thing$"):
        run_all(_fails, ["ok", "bad", "ok"], ["job-0", "job-1", "job-2"])


@pytest.mark.slow
def test_a_worker_that_dies_fails_its_job_in_paper_style_runs(tmp_path):
    from test_executor import toy_job

    log = str(tmp_path / "log")
    with pytest.raises(JobFailed, match=r"^die: worker killed by SIGKILL$"):
        run_all(toy_job, [("a", 0.0, log), ("die", 0.0, log)], ["a", "die"], workers=2)
    assert sorted(line.split()[0] for line in open(log)) == ["a", "die"]


@pytest.mark.parametrize("args, message", [
    (["--workers", "0"], "--workers: must be at least 1, got 0"),
    (["--address", "10.0.0.1:6379"], "--address: only with --backend ray"),
])
@pytest.mark.parametrize("command", ["paper", "ablate"])
def test_bad_executor_options_are_one_line_errors(command, args, message, tmp_path, capsys):
    assert main([command, *args, "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == f"pgmarl-sumo: error: {message}\n"
    assert not (tmp_path / "o").exists()
