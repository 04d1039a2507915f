"""A run's configuration and the jobs it makes: the episode settings are defined once and reach every job."""

from __future__ import annotations

from dataclasses import fields

import pytest

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, prepare
from pgmarl_sumo.sumo.job import EpisodeSettings, Job
from pgmarl_sumo.sumo.rerouters import load_closures
from pgmarl_sumo.sumo_nets import scenario_path

#: a value other than the default for every episode setting but gui (which needs a display)
CHANGED = {"horizon_s": 600.0, "decision_window_s": 4.0, "gui": False, "taxi_dispatch": "greedyClosest",
           "commit": "dispatch", "stall_s": 120.0, "demand": 0.5, "closure_info": "delayed:30",
           "weight": "traveltime", "switch_margin": 0.2, "ties": "solver", "objective": "completion",
           "vrp_effort": 7, "vrp_time_limit_s": 0.5, "value_weight_s": 12.5}


def test_the_settings_are_the_fields_run_and_job_share():
    shared = {f.name for f in fields(RunConfig)} & {f.name for f in fields(Job)}
    assert {f.name for f in fields(EpisodeSettings)} <= shared
    assert set(CHANGED) == {f.name for f in fields(EpisodeSettings)}


def test_every_episode_setting_reaches_every_job(tmp_path):
    cfg = RunConfig(scenario=scenario_path("district10"), episodes=2, strategies=("greedy", "nexthop"),
                    **CHANGED)
    jobs, keys = episode_jobs(prepare(cfg), tmp_path, {})
    assert len(jobs) == len(set(keys)) == 4
    assert all(job.settings() == cfg.settings() for job in jobs)
    assert cfg.settings() != EpisodeSettings()


def test_a_scenario_names_a_bundled_one_or_a_file_and_is_checked_when_built(tmp_path):
    from pgmarl_sumo.core.errors import InputError

    assert RunConfig(scenario="irregular").scenario == scenario_path("irregular")
    assert RunConfig().scenario == scenario_path("district10")
    for bad in ("district1", tmp_path / "missing.sumocfg"):
        try:
            RunConfig(scenario=bad)
        except InputError as exc:
            assert str(exc).startswith(f"RunConfig.scenario: {bad}: scenario file not found")
        else:
            raise AssertionError(f"{bad} was accepted")


def test_one_rule_for_a_scenarios_own_closures(tmp_path):
    """None: the closures.csv beside the .sumocfg, for a bundled scenario and a user's alike; () none."""
    import shutil

    from pgmarl_sumo.core.closures import Closure
    from pgmarl_sumo.sumo.rerouters import load_closures

    bundled = RunConfig(scenario="district10")
    assert bundled.closures == tuple(load_closures(scenario_path("district10").parent / "closures.csv"))
    assert RunConfig(scenario="district10", closures=()).closures == ()
    mine = tmp_path / "mine"
    shutil.copytree(scenario_path("district10").parent, mine)
    (mine / "closures.csv").unlink()
    assert RunConfig(scenario=mine / "district10.sumocfg").closures == ()
    (mine / "closures.csv").write_text("target,begin_s,end_s\nE4F4,30,600\n")
    closures = RunConfig(scenario=mine / "district10.sumocfg").closures
    assert [(c.target, c.begin_s, c.end_s) for c in closures] == [("E4F4", 30.0, 600.0)]
    given = (Closure("E4F4", 10, 20),)
    assert RunConfig(scenario=mine / "district10.sumocfg", closures=given).closures == given


def test_a_jobs_key_data_is_asdicts_without_its_copies():
    """Keys hash plain(job); results saved under asdict's keys must keep them."""
    import dataclasses

    from pgmarl_sumo.core.closures import Closure
    from pgmarl_sumo.core.jobkeys import plain
    from pgmarl_sumo.sumo.tasks import Task

    job = Job(strategy="greedy", episode=3, seed=7, sumocfg="s.sumocfg", tasks=(Task("t0", "E", 1.5, 30.0),),
              depots=(("E", 2.0),), closures=(Closure("E", 1, 5, "x.xml", disallow="passenger"),),
              static_closures=(Closure("F"),), extra_args=("--time-to-teleport", "-1"))
    assert plain(job) == dataclasses.asdict(job)
    cfg = RunConfig(closures=job.closures, depots=(("E4F4", None),) * 3)
    assert plain(cfg) == dataclasses.asdict(cfg)


@pytest.mark.parametrize("suffix", [".csv", ".xml"])
def test_a_schedule_closing_every_edge_at_the_start_is_refused(tmp_path, suffix):
    import sumolib

    net = scenario_path().with_suffix("").with_suffix(".net.xml")
    edges = [e.getID() for e in sumolib.net.readNet(str(net)).getEdges(withInternal=False)]
    path = tmp_path / f"all{suffix}"
    if suffix == ".csv":
        path.write_text("target,begin_s,end_s\n" + "".join(f"{e},0,\n" for e in edges))
    else:
        closing = "".join(f'<closingReroute id="{e}"/>' for e in edges)
        path.write_text(f'<additional><rerouter id="r" edges="A0B0"><interval begin="0" end="1e9">{closing}'
                        "</interval></rerouter></additional>")
    with pytest.raises(InputError, match=f"^{path}, .*: every edge the fleet can use is closed at the start "
                       r"\(0 s\): no open edge for tasks or depots$"):
        prepare(RunConfig(closures=tuple(load_closures(path)), episodes=1))
    prepare(RunConfig(closures=tuple(load_closures(path))[1:], episodes=1))  # one edge open: it runs
