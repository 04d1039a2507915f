"""The ``vrp`` row in the episode loop: sequences from the routing plan, the commitment rule, re-plans."""

from __future__ import annotations

import numpy as np
import pytest
from fake_sim import FakeSim, lattice_network

from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.tasks import Task

OPEN_4X4 = ["....", "....", "....", "...."]
#: two vehicles at the west edge, four tasks: one cluster far east, one task near each vehicle
DEPOTS = (("1,0>1,1", 10.0), ("2,0>2,1", 10.0))
TASKS = (Task("near0", "1,1>1,2", 50.0, 10.0), Task("near1", "2,1>2,2", 50.0, 10.0),
         Task("east0", "0,2>0,3", 50.0, 10.0), Task("east1", "0,3>1,3", 50.0, 10.0),
         Task("east2", "1,3>2,3", 50.0, 10.0))


def run(strategy, tmp_path, tasks=TASKS, **options):
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tuple(tasks), depots=DEPOTS,
              closures=(), static_closures=(), horizon_s=900, out_dir=str(tmp_path), **options)
    ep = ControlledEpisode(job, sim=FakeSim(net), network=net)
    return ep.run(), ep


@pytest.mark.parametrize("commit", ["late", "dispatch"])
@pytest.mark.parametrize("objective", ["makespan", "completion"])
def test_vrp_serves_every_task_within_the_bound(commit, objective, tmp_path):
    result, ep = run("vrp", tmp_path, commit=commit, objective=objective)
    assert result["success"] and result["tasks_done"] == len(TASKS)
    assert result["makespan_bound_s"] <= result["makespan_s"]
    assert result["replans"] >= 1 and result["planner_timeouts"] == 0


def test_a_foreseen_service_end_keeps_the_plan_and_an_arrival_replans(tmp_path):
    result, ep = run("vrp", tmp_path)
    assert result["replans"] == 1  # planned once; every later dispatch was a service end it foresaw
    late = (*TASKS, Task("late", "3,2>3,3", 50.0, 10.0, release_s=40.0))
    result, ep = run("vrp", tmp_path / "late", tasks=late)
    assert result["success"] and result["replans"] == 2


def test_vrp_beats_the_one_task_at_a_time_dispatch_where_sequences_matter(tmp_path):
    """Two tasks in a row along the top and one far south-east: the one-task-at-a-time dispatch gives
    each vehicle one of the pair, so one of them then drives all the way to the far task; the plan
    sends one vehicle along the pair and the other straight to the far task: the free-flow bound."""
    tasks = (Task("a", "0,1>0,2", 50.0, 10.0), Task("b", "0,2>0,3", 50.0, 10.0),
             Task("far", "3,3>3,2", 50.0, 10.0))
    vrp, _ = run("vrp", tmp_path / "vrp", tasks=tasks)
    hungarian, _ = run("hungarian-bfs-replan", tmp_path / "h", tasks=tasks)
    assert vrp["makespan_s"] == vrp["makespan_bound_s"] < hungarian["makespan_s"]


def test_the_first_task_of_each_sequence_is_the_target_and_a_committed_task_is_kept(tmp_path):
    net = lattice_network(OPEN_4X4)
    job = Job(strategy="vrp", episode=0, seed=1, sumocfg="fake", tasks=TASKS, depots=DEPOTS, closures=(),
              static_closures=(), horizon_s=900, out_dir=str(tmp_path), commit="dispatch")
    ep = ControlledEpisode(job, sim=FakeSim(net), network=net)
    steps = ep.steps()
    while not ep.dispatched:
        next(steps)
    ctl, st = ep.controller, ep.state
    for v in range(st.n):
        assert st.target[v] == ctl.sequences[v][0] and st.committed[v]
    held = st.target.copy()
    ctl._facts = None  # force a re-plan: committed vehicles keep their tasks first
    list(ctl.assign(st, np.array([], dtype=np.int64)))
    assert [ctl.sequences[v][0] for v in range(st.n)] == held.tolist()
    steps.close()


def test_the_vrp_options_are_refused_when_out_of_range():
    from pgmarl_sumo.core.errors import InputError
    from pgmarl_sumo.sumo.config import RunConfig

    for bad in ({"vrp_effort": 0}, {"vrp_time_limit_s": 0.0}, {"objective": "fastest"}):
        with pytest.raises((InputError, ValueError)):
            RunConfig(**bad)
