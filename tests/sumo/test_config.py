"""A run's configuration and the jobs it makes: the episode settings are defined once and reach every job."""

from __future__ import annotations

from dataclasses import fields

from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, prepare
from pgmarl_sumo.sumo.job import EpisodeSettings, Job
from pgmarl_sumo.sumo_nets import scenario_path

#: a value other than the default for every episode setting but gui (which needs a display)
CHANGED = {"horizon_s": 600.0, "decision_window_s": 4.0, "gui": False, "taxi_dispatch": "greedyClosest",
           "commit": "dispatch", "stall_s": 120.0, "demand": 0.5, "closure_info": "delayed:30",
           "weight": "traveltime", "switch_margin": 0.2, "ties": "solver"}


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
