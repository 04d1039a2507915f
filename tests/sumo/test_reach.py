"""Which tasks count: reachable from a depot under some true closure state between release and horizon."""

from __future__ import annotations

import numpy as np
from fake_sim import lattice_network

from pgmarl_sumo.core.closures import Closure, ClosureSchedule
from pgmarl_sumo.sumo.reach import reachable_from, reachable_tasks

#: a corridor 0,0 → 0,1 → 0,2 → 0,3 (and back): closing 0,1>0,2 cuts the east end off from the west
ROW = ["...."]


def _setup():
    net = lattice_network(ROW)
    topo = net.topology
    depot = np.array([topo.arc_index("0,0>0,1")])
    task = np.array([topo.arc_index("0,2>0,3")])
    cut = ClosureSchedule((Closure("0,1>0,2", 100.0, 500.0),))
    return net, depot, task, cut


def test_an_arc_behind_a_closure_is_not_reached_and_a_closed_source_may_be_left():
    net, depot, task, _ = _setup()
    topo = net.topology
    closed = np.zeros(topo.n_arcs, dtype=bool)
    closed[topo.arc_index("0,1>0,2")] = True
    assert not reachable_from(net, closed, depot)[task[0]]
    closed[:] = False
    closed[depot] = True  # standing on a closed arc, a vehicle may drive off it
    assert reachable_from(net, closed, depot)[task[0]]


def test_a_task_counts_if_any_state_between_its_release_and_the_horizon_admits_a_route():
    net, depot, task, cut = _setup()
    tasks = np.repeat(task, 3)
    release = np.array([0.0, 200.0, 200.0])
    # released before the cut: reachable; released during it with the horizon at its end: not;
    # with a horizon past its end, the state after it counts
    assert reachable_tasks(net, cut, depot, tasks, release, 0.0, 500.0).tolist() == [True, False, False]
    assert reachable_tasks(net, cut, depot, tasks, release, 0.0, 501.0).tolist() == [True, True, True]


def test_a_task_released_at_or_after_the_horizon_and_a_depot_closed_at_the_start_reach_nothing():
    net, depot, task, _ = _setup()
    none = ClosureSchedule(())
    assert reachable_tasks(net, none, depot, task, np.array([900.0]), 0.0, 900.0).tolist() == [False]
    held = ClosureSchedule((Closure("0,0>0,1", 0.0, 50.0),))  # its vehicle never enters
    assert reachable_tasks(net, held, depot, task, np.array([0.0]), 0.0, 900.0).tolist() == [False]
    assert reachable_tasks(net, held, depot, task, np.array([0.0]), 60.0, 900.0).tolist() == [True]
