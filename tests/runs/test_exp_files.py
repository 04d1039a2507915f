"""The learning experiments' sweep files: the pre-registered settings; reduced files, the same rows."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest

from pgmarl_sumo.runs.sweep import load_sweep

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def settings(name: str) -> list[dict]:
    sweep = load_sweep(EXAMPLES / name, EXAMPLES / "unused")
    return [{f.name: getattr(c.cfg, f.name) for f in fields(c.cfg) if f.name != "episodes"}
            for c in sweep.cells]


@pytest.mark.parametrize("experiment", ["exp-arrivals", "exp-worksites"])
def test_a_reduced_file_runs_the_same_cells_on_fewer_episodes(experiment):
    full, reduced = (load_sweep(EXAMPLES / f"{n}.toml", EXAMPLES / "unused").cells
                     for n in (experiment, f"{experiment}-reduced"))
    assert settings(f"{experiment}.toml") == settings(f"{experiment}-reduced.toml")
    assert {c.cfg.episodes for c in full} == {20} and max(c.cfg.episodes for c in reduced) < 20


def test_the_files_hold_the_pre_registered_settings():
    arrivals = load_sweep(EXAMPLES / "exp-arrivals.toml", EXAMPLES / "unused").cells
    assert {c.cfg.scenario.stem for c in arrivals} == {"district10", "irregular"}
    for c in arrivals:
        learned = tuple(f"{row}-s{seed}" for row in ("vrp-value", "vrp-value-weighted", "vrp-potential")
                        for seed in (0, 1, 2))
        assert c.cfg.strategies == ("hungarian-bfs-replan", "vrp", "vrp-centroids", "vrp-sampled", *learned,
                                    "vrp-oracle")
        assert (c.cfg.fleet, c.cfg.tasks, c.cfg.arrivals, c.cfg.hotspots, c.cfg.horizon_s, c.cfg.objective,
                c.cfg.seed, c.cfg.closures) == (3, 12, "poisson:30", "3:300", 3600, "completion", 1, ())
    works = load_sweep(EXAMPLES / "exp-worksites.toml", EXAMPLES / "unused").cells
    assert {(c.cfg.scenario.stem, c.cfg.closure_info) for c in works} == {
        (s, i) for s in ("district10", "irregular") for i in ("global", "local")}
    for c in works:
        assert c.cfg.strategies == ("hungarian-bfs-replan", "nexthop")
        assert (c.cfg.worksites, c.cfg.fleet, c.cfg.tasks, c.cfg.horizon_s, c.cfg.seed, c.cfg.closures) == (
            "5:0.5:300-1500", 3, 8, 1800, 1, ())
