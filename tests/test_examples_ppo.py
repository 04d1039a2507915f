"""The PPO examples run end to end in ``--smoke`` mode (needs the ``rl`` extra: skipped without torch).

Each trains a few hundred steps, evaluates on a baseline folder's own episodes and writes
the baseline's rows beside PPO's, as ``docs/results/ppo.md`` uses them; warnings are errors.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytest.importorskip("torch")
pytest.importorskip("supersuit")

ROOT = Path(__file__).resolve().parent.parent


def example(name: str, *args: str) -> str:
    out = subprocess.run([sys.executable, "-W", "error", str(ROOT / "examples" / name), "--smoke", *args],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_ppo_grid_smoke(short_paper_run, tmp_path):
    _, paper = short_paper_run
    example("ppo_grid.py", "--baseline", str(paper), "--out", str(tmp_path / "ppo"))
    base, both = pd.read_csv(paper / "eval.csv"), pd.read_csv(tmp_path / "ppo" / "eval.csv")
    ppo = both[both.strategy == "ppo"]
    assert list(both.columns) == list(base.columns)
    assert ppo.iteration.tolist() == sorted(set(base.iteration)) and len(both) == len(base) + len(ppo)
    assert (ppo.makespan <= 200).all() and (ppo.makespan[~ppo.success] == 200).all()
    curve = pd.read_csv(tmp_path / "ppo" / "learning_curve.csv")
    assert curve.agent_steps.iloc[-1] >= 384


def test_ppo_sumo_smoke(tmp_path):
    run = tmp_path / "run"
    subprocess.run([sys.executable, "-m", "pgmarl_sumo", "run", "district10", "--fleet", "2", "--tasks", "2",
                    "--horizon", "300", "--episodes", "2", "--strategies", "nexthop", "--quiet", "--out",
                    str(run)], check=True, capture_output=True, cwd=ROOT)
    example("ppo_sumo.py", "--baseline", str(run), "--out", str(tmp_path / "ppo"))
    base, both = pd.read_csv(run / "episodes.csv"), pd.read_csv(tmp_path / "ppo" / "episodes.csv")
    ppo = both[both.strategy == "ppo"].set_index("episode")
    assert ppo.index.tolist() == [0, 1]
    # PPO played the run's own episodes: the same SUMO seeds
    assert ppo.seed.tolist() == base.set_index("episode").loc[[0, 1], "seed"].tolist()
    assert (ppo.tasks_done <= 2).all() and (ppo.makespan_s <= 300).all()
    assert len(pd.read_csv(tmp_path / "ppo" / "learning_curve.csv")) >= 1
