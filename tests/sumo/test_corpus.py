"""End to end on a corpus of scenarios generated with SUMO's own tools (slow).

Every scenario of ``scenario_factory.SPECS`` runs through :func:`run_scenario`
with two route-planning strategies and a runtime closure of a central edge:
every task that is reachable at the end is done, and no fleet vehicle enters
the closed edge while it is closed.
"""

from __future__ import annotations

import pandas as pd
import pytest
from scenario_factory import SPECS

from pgmarl_sumo.runs.sumo_run import run_scenario
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.preflight import check_scenario

pytestmark = pytest.mark.slow

STRATEGIES = ("hungarian-bfs-replan", "hungarian-bfs")
#: An entry observed this soon after a closure starts was committed before it (one sample, 1 s).
ENTRY_GRACE_S = 1.0


@pytest.mark.parametrize("name", list(SPECS))
def test_preflight_reads_each_scenarios_times(scenario_corpus, name):
    spec, scenario = SPECS[name], scenario_corpus.get(name)
    info = check_scenario(scenario.cfg)
    assert info.begin_s == spec.begin_s
    assert info.step_length_s == float(spec.options.get("step-length", 1))
    assert info.teleporting == (name != "no-teleport")


def entries(trajectories: pd.DataFrame) -> pd.DataFrame:
    """The samples at which a fleet vehicle is first seen on an edge (edge changed since its last sample)."""
    t = trajectories.sort_values(["strategy", "episode", "vehicle", "time_s"])
    previous = t.groupby(["strategy", "episode", "vehicle"]).edge.shift()
    return t[previous.notna() & (t.edge != previous)]


def test_entries_finds_the_first_sample_on_each_edge():
    t = pd.DataFrame({"strategy": "s", "episode": 0, "vehicle": ["a"] * 4 + ["b"] * 2,
                      "time_s": [0, 1, 2, 3, 0, 1], "edge": ["x", "x", "y", "x", "y", "y"]})
    assert entries(t)[["vehicle", "time_s", "edge"]].values.tolist() == [["a", 2, "y"], ["a", 3, "x"]]


@pytest.mark.parametrize("name", list(SPECS))
def test_scenario_runs_end_to_end_and_obeys_its_closure(scenario_corpus, name, tmp_path):
    scenario = scenario_corpus.get(name)
    cfg = RunConfig(scenario=scenario.cfg, fleet=2, tasks=3, strategies=STRATEGIES,
                    closures=(scenario.closure,), episodes=1, seed=0, horizon_s=600.0, workers=2)
    out = run_scenario(cfg, progress=False).save(tmp_path / "out")
    episodes = pd.read_csv(out / "episodes.csv", keep_default_na=False)
    assert episodes.error.eq("").all(), episodes.error.tolist()
    assert sorted(episodes.strategy) == sorted(STRATEGIES)
    assert (episodes.tasks_done + episodes.tasks_unreachable == episodes.n_tasks).all(), \
        episodes[["strategy", "tasks_done", "tasks_unreachable", "n_tasks"]].to_dict("records")
    assert (episodes.closures_applied >= 1).all()

    (closure,) = pd.read_csv(out / "closures.csv", dtype={"target": str}).itertuples()
    assert closure.target == scenario.closure.target
    entered = entries(pd.read_parquet(out / "trajectories.parquet"))
    during = entered[(entered.edge == closure.target) & (entered.time_s > closure.begin_s + ENTRY_GRACE_S)
                     & (entered.time_s < closure.end_s)]
    assert during.empty, during[["strategy", "vehicle", "time_s"]].to_dict("records")
