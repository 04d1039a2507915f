"""Runtime closures against real SUMO traffic, and the fleet's own records (slow)."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.sumo.adapter import config_files, load_network
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.tasks import sample_points, sample_tasks
from pgmarl_sumo.sumo.worker import run_job

pytestmark = pytest.mark.slow


def heading_into_closure(vehroutes, closure) -> list[str]:
    """Vehicles departing during the closure whose driven route entered the edge before the closed one
    while it was closed, still routed through it."""
    bad = []
    for veh in ET.parse(vehroutes).getroot().iter("vehicle"):
        depart = float(veh.get("depart"))
        route = veh.find("route")
        edges = route.get("edges").split()
        exits = [float(x) for x in route.get("exitTimes", "").split()]
        if depart <= closure.begin_s or closure.target not in edges[1:]:
            continue
        i = edges.index(closure.target)
        entered_before = depart if i == 1 else exits[i - 2]
        if closure.begin_s <= entered_before < closure.end_s:
            bad.append(veh.get("id"))
    return bad


@pytest.fixture(scope="module")
def grid_job(scenario_corpus, tmp_path_factory):
    sc = scenario_corpus.get("gui-only")
    net = load_network(sc.cfg)
    rng = np.random.default_rng(0)
    tasks = sample_tasks(net, 3, rng)
    depots = sample_points(net, 2, rng, exclude={t.edge for t in tasks})
    work = tmp_path_factory.mktemp("live")
    job = Job(strategy="hungarian-bfs-replan", episode=0, seed=3, sumocfg=str(sc.cfg), tasks=tuple(tasks),
              depots=tuple(depots), closures=(sc.closure,), static_closures=(), horizon_s=500.0,
              out_dir=str(work / "job"))
    return job, sc.closure, work, config_files(sc.cfg, "route-files")


def scheduled_through_closure(route_files, closure) -> list[str]:
    """Background vehicles whose scheduled route (the scenario's route file) runs through the closed edge
    and that depart while it is closed: those a closure applied only at its start would leave waiting."""
    return [v.get("id") for f in route_files for v in ET.parse(f).getroot().iter("vehicle")
            if closure.begin_s < float(v.get("depart")) < closure.end_s
            and closure.target in v.find("route").get("edges").split()]


def test_traffic_departing_during_a_closure_is_routed_round_it(grid_job):
    job, closure, work, route_files = grid_job
    out = work / "vehroutes.xml"
    args = ("--vehroute-output", str(out), "--vehroute-output.exit-times", "true",
            "--vehroute-output.last-route", "true", "--vehroute-output.write-unfinished", "true")
    result = run_job(dataclasses.replace(job, extra_args=args))
    assert result["error"] == "", result.get("traceback")
    assert len(scheduled_through_closure(route_files, closure)) > 0  # the check has something to find
    assert heading_into_closure(out, closure) == []


def test_trajectories_are_clean_and_add_up_to_the_distance(grid_job):
    job = grid_job[0]
    result = run_job(job)
    t = result["trajectories"]
    assert set(t.state) <= {"driving", "stopped", "teleporting", "pending"}
    assert not ((t.x == -1073741824.0) | (t.y == -1073741824.0)).any()
    steps = t.sort_values(["vehicle", "time_s"]).groupby("vehicle")[["x", "y"]].diff().dropna()
    travelled = float(np.hypot(steps.x, steps.y).sum())
    # the path through the samples also has the lateral moves into and out of parking
    assert travelled == pytest.approx(result["distance_m"], rel=0.02)
    last = t.sort_values("time_s").groupby("vehicle").odometer_m.last()
    assert last.sum() == pytest.approx(result["distance_m"], rel=0.01)
    assert pd.api.types.is_float_dtype(t.x)


def _episode(job, work, **changes):
    """An in-process episode of ``job`` with ``changes``, in a folder of its own, that logs when the
    platform learned of a closure change."""
    from pgmarl_sumo.sumo.controlled import ControlledEpisode

    out = work / "-".join(f"{k}-{changes[k]}".replace(":", "-") for k in ("closure_info", "weight")
                          if k in changes)
    out.mkdir(parents=True, exist_ok=True)
    ep = ControlledEpisode(dataclasses.replace(job, out_dir=str(out), **changes))
    ep.learned = []
    on_closure = ep.on_closure

    def logged():
        ep.learned.append(ep.sim.time)
        on_closure()

    ep.on_closure = logged
    return ep


def test_a_delayed_platform_learns_of_the_closure_after_the_delay(grid_job):
    job, closure, work, _ = grid_job
    ep = _episode(job, work, closure_info="delayed:45")
    result = ep.run()
    assert ep.learned[:1] == [closure.begin_s + 45]  # the episode may end before the reopening is known
    assert result["closures_applied"] == 1 and result["tasks_done"] == len(job.tasks)


def test_a_local_platform_learns_of_the_closure_only_from_its_fleet(grid_job):
    from pgmarl_sumo.sumo.tasks import Task

    job, closure, work, _ = grid_job
    # a task on the closed edge draws the fleet to it; the closure starts after the fleet set off
    cut_closure = dataclasses.replace(closure, begin_s=5.0)
    ep = _episode(job, work, closure_info="local", closures=(cut_closure,),
                  tasks=(*job.tasks, Task("on-the-cut", closure.target, 5.0, 5.0)))
    cut = ep.topology.arc_index(closure.target)
    reports = []
    sighted = ep.closures.knowledge.sighted

    def logged(t, arcs):
        if t > cut_closure.begin_s and (ep.topology.arc_dst[arcs] == ep.topology.arc_src[cut]).any():
            reports.append(t)
        sighted(t, arcs)

    ep.closures.knowledge.sighted = logged
    result = ep.run()
    assert reports and ep.learned[0] == reports[0]  # known when a fleet vehicle first came near it
    assert result["tasks_done"] == len(job.tasks) + 1  # served once the reopening was known


def test_traveltime_weight_follows_the_live_edge_speeds(grid_job):
    job, _, work, _ = grid_job
    ep = _episode(job, work, weight="traveltime")
    free_flow = ep.router.step_cost.copy()
    result = ep.run()
    assert result["tasks_done"] == len(job.tasks)
    assert ep.travel.updates >= 2  # free flow at the start, then live times each period
    assert (ep.router.step_cost > free_flow * 1.05).any()  # traffic slowed some edge down


@pytest.mark.parametrize(("strategy", "info"), [("nexthop", "global"), ("hungarian-bfs-replan", "local:60")])
def test_a_vehicle_on_the_edge_before_a_closure_that_starts_drives_round_it_in_district10(strategy, info,
                                                                                       tmp_path):
    """The run's F1F2/F2F3 case: a vehicle on F1F2 with F2F3 chosen next when F2F3 closes. Before, no
    edge-by-edge vehicle was re-decided on a closure (it stood at the junction until SUMO teleported it
    and it was lost), and a route vehicle only once the platform knew (here 60 s after its report)."""
    from pgmarl_sumo import sumo_nets
    from pgmarl_sumo.core.closures import Closure
    from pgmarl_sumo.sumo.rerouters import sumocfg_closures
    from pgmarl_sumo.sumo.tasks import Task

    cfg = sumo_nets.scenario_path("district10")
    job = Job(strategy=strategy, episode=0, seed=7, sumocfg=str(cfg), tasks=(Task("t", "F3F4", 40.0, 10.0),),
              depots=(("F0F1", 20.0),), closures=(), static_closures=tuple(sumocfg_closures(cfg)),
              horizon_s=400.0, out_dir=str(tmp_path / "free"), closure_info=info)
    free = run_job(job)
    assert free["error"] == "" and free["success"], free.get("traceback")
    on_f1f2 = float(free["trajectories"].query("edge == 'F1F2'").time_s.min())  # heading for F2F3
    cut = Closure("F2F3", on_f1f2 + 2.0, on_f1f2 + 300.0)
    result = run_job(dataclasses.replace(job, closures=(cut,), out_dir=str(tmp_path / "cut")))
    assert result["error"] == "", result.get("traceback")
    assert result["success"] and result["fleet_lost"] == 0 and result["fleet_teleports"] == 0
    assert result["makespan_s"] < cut.end_s - 60.0  # the detour round the walls, not the reopening
    assert "F2F3" not in set(result["trajectories"].query(f"time_s < {cut.end_s}").edge)


@pytest.mark.parametrize("strategy", ["sumo-taxi", "hungarian-bfs-replan"])
def test_a_request_is_served_only_after_its_release_in_sumo(strategy, grid_job, tmp_path):
    from pgmarl_sumo.sumo.tasks import Task

    job, _, _, _ = grid_job
    first = job.tasks[0]  # the taxi's pick-up time is one for the fleet: the tasks' service time
    late = Task("late", first.edge, first.pos, first.service_s, release_s=90.0)
    result = run_job(dataclasses.replace(job, strategy=strategy, tasks=(late, *job.tasks[1:]),
                                         closures=(), out_dir=str(tmp_path)))
    assert result["error"] == "", result.get("traceback")
    tasks = result["tasks"].set_index("task_id")
    assert result["success"] and (tasks.status == "done").all()
    assert tasks.at["late", "service_start_s"] >= job.begin_s + 90.0
    served = tasks.at["late", "done_at_s"] - tasks.at["late", "service_start_s"]
    assert served == pytest.approx(first.service_s, abs=1.0)
    assert result["idle_s"] > 0 and result["completion_mean_s"] > 0
