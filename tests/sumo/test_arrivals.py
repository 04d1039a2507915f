"""Tasks that arrive: release times, the Poisson process over hot spots, and dispatch on arrival."""

from __future__ import annotations

import numpy as np
import pytest
from fake_sim import FakeSim, lattice_network

from pgmarl_sumo.sumo.arrivals import Arrivals, Hotspots, sample_arrivals
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.state import TaskStatus
from pgmarl_sumo.sumo.tasks import Task, read_tasks

OPEN_4X4 = ["....", "....", "....", "...."]
DEPOTS = (("2,0>2,1", 20.0), ("0,3>1,3", 20.0))
TASKS = (Task("now", "0,0>0,1", 50.0, 10.0), Task("later", "3,2>3,3", 50.0, 10.0, release_s=120.0),
         Task("last", "1,3>2,3", 50.0, 10.0, release_s=200.0))


def _episode(strategy: str, tmp_path, tasks=TASKS, horizon=900.0) -> ControlledEpisode:
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tasks, depots=DEPOTS, closures=(),
              static_closures=(), horizon_s=horizon, out_dir=str(tmp_path))
    return ControlledEpisode(job, sim=FakeSim(net), network=net)


@pytest.mark.parametrize(("text", "rate"), [("none", None), ("poisson:60", 60.0), ("poisson:2.5", 2.5)])
def test_arrival_settings_parse(text, rate):
    parsed = Arrivals.parse(text)
    assert (parsed.rate_per_hour if parsed else None) == rate


@pytest.mark.parametrize("text", ["poisson", "poisson:0", "poisson:-3", "poisson:x", "uniform:5", ""])
def test_bad_arrival_settings_are_refused(text):
    with pytest.raises(ValueError, match="none or poisson:RATE_PER_HOUR"):
        Arrivals.parse(text)


@pytest.mark.parametrize(("text", "spots"), [("none", None), ("3", Hotspots(3)),
                                             ("2:150", Hotspots(2, 150.0))])
def test_hotspot_settings_parse(text, spots):
    assert Hotspots.parse(text) == spots


@pytest.mark.parametrize("text", ["0", "2:0", "x", "2:y", "1.5"])
def test_bad_hotspot_settings_are_refused(text):
    with pytest.raises(ValueError, match="K or K:RADIUS_M"):
        Hotspots.parse(text)


def test_release_times_are_a_poisson_process_of_the_rate():
    times = Arrivals(120.0).release_times(4000, np.random.default_rng(0))
    gaps = np.diff(np.r_[0.0, times])
    assert (gaps >= 0).all() and gaps.mean() == pytest.approx(30.0, rel=0.05)  # 120 per hour
    assert gaps.std() == pytest.approx(30.0, rel=0.08)  # exponential: as spread as it is long


def test_hot_spots_are_fixed_per_scenario_while_each_episodes_requests_differ():
    from pgmarl_sumo.sumo.adapter import load_network
    from pgmarl_sumo.sumo_nets import scenario_path

    net = load_network(scenario_path("irregular"))
    spots = Hotspots(2, 250.0)
    assert np.array_equal(spots.centres(net), spots.centres(load_network(scenario_path("irregular"))))
    topo = net.topology
    draws = [sample_arrivals(net, 40, Arrivals(60.0), spots, np.random.default_rng(s), 30.0) for s in (1, 2)]
    assert [t.edge for t in draws[0]] != [t.edge for t in draws[1]]
    for tasks in draws:
        arcs = np.array([topo.arc_index(t.edge) for t in tasks])
        mid = (topo.xy[topo.arc_src[arcs]] + topo.xy[topo.arc_dst[arcs]]) / 2
        near = np.linalg.norm(mid[:, None] - spots.centres(net)[None], axis=2).min(axis=1)
        assert (near <= 250.0).all()
        assert [t.release_s for t in tasks] == sorted(t.release_s for t in tasks)


@pytest.mark.parametrize("strategy", ["hungarian-bfs-replan", "nexthop", "vrp"])
def test_no_vehicle_heads_for_a_task_before_its_release_and_dispatch_runs_on_arrival(strategy, tmp_path):
    ep = _episode(strategy, tmp_path)
    steps, seen_early, started = ep.steps(), [], {}
    try:
        while True:
            t = next(steps)
            st = ep.state
            for k, task in enumerate(TASKS):
                if t - ep.job.begin_s < task.release_s and (st.target == k).any():
                    seen_early.append((t, task.task_id))
                if (st.target == k).any():
                    started.setdefault(task.task_id, t)
    except StopIteration as end:
        result = end.value
    assert seen_early == []
    # dispatched at the release, seen after that step: a free vehicle was sent at once
    assert started["later"] == 120.0 + 1.0 and started["last"] == 200.0 + 1.0
    tasks = result["tasks"].set_index("task_id")
    assert result["success"] and (tasks.status == "done").all()
    assert tasks.release_s.tolist() == [0.0, 120.0, 200.0]
    service = tasks.done_at_s - tasks.service_start_s
    assert service.tolist() == pytest.approx([10.0, 10.0, 10.0], abs=1.0)
    completion = tasks.done_at_s - tasks.release_s
    assert result["completion_mean_s"] == pytest.approx(completion.mean())
    assert result["wait_mean_s"] == pytest.approx((tasks.service_start_s - tasks.release_s).mean())
    assert result["idle_s"] > 100.0  # both vehicles waited for the later tasks
    assert 0 < result["makespan_bound_s"] <= result["makespan_s"]
    assert result["makespan_bound_s"] >= 200.0 + 10.0  # the last task is released at 200 s


def test_a_task_released_at_the_horizon_is_unreleased_and_does_not_fail_the_episode(tmp_path):
    tasks = (TASKS[0], Task("too-late", "3,2>3,3", 50.0, 10.0, release_s=900.0))
    result = _episode("hungarian-bfs-replan", tmp_path, tasks).run()
    assert result["success"] and result["tasks"].status.tolist() == ["done", "unreleased"]
    assert result["makespan_s"] < 900


def test_an_open_task_at_the_horizon_counts_its_completion_at_the_horizon(tmp_path):
    far = (Task("late", "3,2>3,3", 50.0, 10.0, release_s=880.0),)
    result = _episode("hungarian-bfs-replan", tmp_path, far).run()
    assert not result["success"] and result["completion_mean_s"] == pytest.approx(900.0 - 880.0)


def test_a_tasks_file_may_give_release_times(tmp_path):
    net = lattice_network(OPEN_4X4)
    path = tmp_path / "tasks.csv"
    path.write_text("task_id,edge,pos,service_s,release_s\na,0,0>0,1,50,10,0\nb,3,2>3,3,50,10,75.5\n"
                    .replace("0,0>0,1", '"0,0>0,1"').replace("3,2>3,3", '"3,2>3,3"'))
    assert [t.release_s for t in read_tasks(path, net)] == [0.0, 75.5]
    path.write_text('task_id,edge,pos,service_s,release_s\na,"0,0>0,1",50,10,-1\n')
    with pytest.raises(Exception, match="line 2: release_s: must be a finite number ≥ 0"):
        read_tasks(path, net)
    assert TaskStatus.FUTURE not in {TaskStatus(s) for s in (0, 1, 2)}
