"""A makespan no execution of a SUMO episode can beat: the free-flow bound.

Every vehicle drives from its depot at its top speed on every edge — the fleet vType's ``maxSpeed``,
capped by the edge's speed limit times the vehicle's speed factor (the highest of the fleet's) — with
no other traffic, no acceleration and no time at junctions; an edge is closed only if closures hold it
for the whole episode; each task takes its service time and starts no earlier than its release. The
split of the tasks among the vehicles and each one's visiting order are exact
(:func:`pgmarl_sumo.allocation.bounds.fleet_bounds`), so past
:data:`~pgmarl_sumo.allocation.bounds.MAX_TASKS` tasks there is no bound (NaN). ``docs/metrics.md``
states the assumptions.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pgmarl_sumo.allocation.bounds import MAX_TASKS, fleet_bounds
from pgmarl_sumo.core.closures import ClosureSchedule
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.reach import closure_states
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.tasks import Task


def free_flow_router(network: SumoNetwork, schedule: ClosureSchedule, begin_s: float, end_s: float,
                     max_speed: float, speed_factor: float) -> TurnRouter:
    """Travel times at the top speed on the network with the edges closed for the whole episode closed."""
    closed = np.ones(network.topology.n_arcs, dtype=bool)
    for _, _, mask in closure_states(network, schedule, begin_s, end_s):
        closed &= mask
    topo = replace(network.topology, closed=closed, version=0)
    router = TurnRouter(replace(network, topology=topo), "traveltime")
    speed = np.minimum(max_speed, speed_factor * network.speed_limit)
    router.set_step_cost(topo.arc_length / speed)
    return router


def makespan_bound(router: TurnRouter, depots: list[tuple[int, float]], tasks: list[Task],
                   task_arcs: np.ndarray) -> float:
    """The least makespan (s) of serving ``tasks`` from ``depots`` ((arc, pos) each) with travel times of
    ``router`` (:func:`free_flow_router`); NaN past the exact bound's task limit, 0 without tasks."""
    if len(tasks) > MAX_TASKS:
        return math.nan
    if not tasks or not depots:
        return 0.0 if not tasks else math.inf
    pos = np.array([t.pos for t in tasks])
    start = router.point_costs([a for a, _ in depots], [p for _, p in depots], task_arcs, pos)
    between = router.point_costs(task_arcs, pos, task_arcs, pos)
    np.fill_diagonal(between, 0.0)
    service = np.array([t.service_s for t in tasks])
    release = np.array([t.release_s for t in tasks])
    return fleet_bounds(start, between, service, release)[1]
