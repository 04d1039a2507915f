"""Shared fixtures: tiny maps and one short paper run reused by several tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.runs.paper import PaperConfig, run_paper


@pytest.fixture(scope="session")
def short_paper_cfg() -> PaperConfig:
    return PaperConfig(tests=6, seed=3, q=QConfig(episodes=150))


@pytest.fixture(scope="session")
def short_paper_run(short_paper_cfg, tmp_path_factory):
    report = run_paper(short_paper_cfg, progress=False)
    out = report.save(tmp_path_factory.mktemp("paper") / "out")
    return report, out


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance with 2 CPUs whose workers can import the test modules and their helpers."""
    ray = pytest.importorskip("ray")
    here = Path(__file__).parent
    path = os.pathsep.join(str(d) for d in (here, *sorted(p for p in here.iterdir() if p.is_dir())))
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    yield ray
    ray.shutdown()


@pytest.fixture(scope="session")
def scenario_corpus(tmp_path_factory):
    """SUMO scenarios generated with SUMO's tools on first use (see ``scenario_factory``)."""
    from scenario_factory import Corpus

    return Corpus(tmp_path_factory.mktemp("corpus"))
