"""Vehicle routing over open tasks: each vehicle's sequence of tasks from where it is.

A :class:`VrpInstance` holds costs from each vehicle's start to each task, between tasks, each task's
service time, the time each vehicle is free at its start and, optionally, each task's release (the
earliest start of its service: a vehicle that comes sooner waits; routes are open: a vehicle ends at
its last task). Two objectives: ``makespan`` (the latest end of any vehicle's sequence) and
``completion`` (the sum of the tasks' service ends), to which an instance may add a cost for where each
route ends (``terminal``: what leaving a vehicle there costs, in the objective's unit; completion
only). :func:`solve` states each with the solver that does it well (``benchmarks/bench_vrp.py``): the
makespan with PyVRP's hybrid genetic search, whose objective is a sum, as a bisection over a shift
duration every route must keep; the completion sum with OR-Tools' routing library (soft bounds on the
arrival times). Both start from a previous plan
completed earliest-end first (:func:`append_greedily`) and are bounded by iterations or solutions
(deterministic for a seed) and a wall-clock safety limit. :func:`exact_cost` is the exact dynamic
program over subsets for small instances (the test oracle); :func:`plan_cost` evaluates sequences.
Costs are floats (``inf``: no route); the solvers work in integers of 1/:data:`SCALE`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pgmarl_sumo.allocation.bounds import split_cost, walk_costs

Objective = Literal["makespan", "completion"]
#: solver units per cost unit (tenths of a second or of a metre)
SCALE = 10
#: the integer cost of a leg without a route: never worth taking
NO_ROUTE = 10**9
#: OR-Tools: weight of the completion sum against the total work (driving and service), its tie-break
PRIMARY_WEIGHT = 100
#: PyVRP: the bisection stops when the makespan is known to within this fraction
BISECTION_TOLERANCE = 0.005


@dataclass(frozen=True)
class VrpInstance:
    """Open-route VRP data: ``start[i, k]`` from vehicle i's start to task k, ``between[j, k]`` from task j
    to task k, ``service[k]``, ``free_at[i]`` (when vehicle i is free at its start), ``release[k]`` (no
    service of task k starts before it; None: every task is released), ``terminal`` (``(vehicles +
    tasks,)``, non-negative: the cost of a route that ends at vehicle i's start, entry i, or at task k,
    entry vehicles + k; None: no such cost)."""

    start: np.ndarray
    between: np.ndarray
    service: np.ndarray
    free_at: np.ndarray
    release: np.ndarray | None = None
    terminal: np.ndarray | None = None

    @property
    def released(self) -> bool:
        """Whether every task may be served at once (no release lies ahead)."""
        return self.release is None or not (self.release > 0).any()

    def ready(self) -> np.ndarray:
        """``(tasks,)`` each task's release (zeros when there are none)."""
        return np.zeros(self.n_tasks) if self.release is None else np.asarray(self.release, dtype=float)

    @property
    def n_vehicles(self) -> int:
        return self.start.shape[0]

    @property
    def n_tasks(self) -> int:
        return self.start.shape[1]


def plan_cost(inst: VrpInstance, routes: list[list[int]], objective: Objective) -> float:
    """The objective of ``routes`` (one task sequence per vehicle), the terminal costs included."""
    ends, completions, ready = [], [], inst.ready()
    terminal = 0.0
    for i, route in enumerate(routes):
        t, here = float(inst.free_at[i]), None
        for k in route:
            leg = inst.start[i, k] if here is None else inst.between[here, k]
            t = max(t + leg, ready[k]) + inst.service[k]
            completions.append(t)
            here = k
        ends.append(t)
        if inst.terminal is not None:
            terminal += float(inst.terminal[i if here is None else inst.n_vehicles + here])
    return max(ends, default=0.0) if objective == "makespan" else float(np.sum(completions)) + terminal


def _latencies(start: np.ndarray, between: np.ndarray, service: np.ndarray) -> np.ndarray:
    """``(vehicles, 2**M)`` least sum of service ends of each vehicle serving each subset (walks built
    backwards: the leg into a task counts once for every task served from it on)."""
    n, m = start.shape
    masks = np.arange(1 << m)
    size = np.array([bin(s).count("1") for s in masks])
    # first[s, j]: least sum over the subset s served from task j (first in s), times from j's arrival
    first = np.full((masks.size, m), np.inf)
    for j in range(m):
        first[1 << j, j] = service[j]
    for c in range(2, m + 1):
        for s in masks[size == c]:
            for j in np.flatnonzero((s >> np.arange(m)) & 1):
                rest = s ^ (1 << j)
                ks = np.flatnonzero((rest >> np.arange(m)) & 1)
                first[s, j] = service[j] * c + np.min(between[j, ks] * (c - 1) + first[rest, ks])
    out = np.full((n, masks.size), np.inf)
    out[:, 0] = 0.0
    with np.errstate(invalid="ignore"):
        out[:, 1:] = np.min(start[:, None, :] * size[None, 1:, None] + first[None, 1:, :], axis=2)
    return out


def exact_cost(inst: VrpInstance, objective: Objective) -> float:
    """The optimum of ``inst`` by dynamic programming over subsets (exponential: small instances only;
    ``ValueError`` for an instance with releases ahead or terminal costs, which the program does not
    model)."""
    if not inst.released or inst.terminal is not None:
        raise ValueError("exact_cost: the dynamic program models neither release times nor terminal costs")
    start = inst.start + inst.free_at[:, None]
    if objective == "makespan":
        walks = walk_costs(start, inst.between, inst.service)
        walks[:, 0] = inst.free_at
        return split_cost(walks, np.maximum)
    return split_cost(_latencies(start, inst.between, inst.service), np.add)


def append_greedily(inst: VrpInstance, routes: list[list[int]] | None = None) -> list[list[int]]:
    """``routes`` (default: none) with every task they miss appended, one at a time, where it ends
    soonest: the vehicle and task whose service would end first."""
    n, m, ready = inst.n_vehicles, inst.n_tasks, inst.ready()
    routes = [list(r) for r in routes] if routes else [[] for _ in range(n)]
    left = np.ones(m, dtype=bool)
    end = inst.free_at.astype(float).copy()
    arrive = np.empty((n, m))
    for i, route in enumerate(routes):
        here = None
        for k in route:
            end[i] = max(end[i] + (inst.start[i, k] if here is None else inst.between[here, k]),
                         ready[k]) + inst.service[k]
            left[k], here = False, k
        arrive[i] = np.maximum(end[i] + (inst.start[i] if here is None else inst.between[here]), ready) \
            + inst.service
    arrive[:, ~left] = np.inf
    best = arrive.argmin(axis=1) if m else np.zeros(n, dtype=np.int64)  # per vehicle, its soonest task
    for _ in range(int(left.sum())):
        i = int(np.argmin(arrive[np.arange(n), best]))  # the first vehicle of the soonest (first) task
        k = int(best[i])
        if not np.isfinite(arrive[i, k]):  # no vehicle reaches the rest: the first task each is left
            i, k = 0, int(np.flatnonzero(left)[0])
        routes[i].append(k)
        left[k], end[i] = False, arrive[i, k]
        arrive[:, k] = np.inf
        arrive[i] = np.where(left, np.maximum(end[i] + inst.between[k], ready) + inst.service, np.inf)
        stale = np.flatnonzero(best == k)
        best[stale] = arrive[stale].argmin(axis=1)
        best[i] = arrive[i].argmin()
    return routes


def _units(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), np.round(np.where(np.isfinite(x), x, 0.0) * SCALE), NO_ROUTE).astype(
        np.int64)


def _lower_bound(inst: VrpInstance) -> float:
    """No plan ends before every task's nearest vehicle could have served it, nor before a vehicle is free."""
    nearest = np.maximum(np.min(inst.start + inst.free_at[:, None], axis=0), inst.ready()) + inst.service
    reachable = nearest[np.isfinite(nearest)]
    return float(max(reachable.max(initial=0.0), inst.free_at.max(initial=0.0)))


def _pyvrp_data(inst: VrpInstance):
    """The instance for PyVRP, every route's shift still open: depots are the vehicles' starts and one
    sink every route ends at (free of cost), clients the tasks; a route starts when its vehicle is free
    (a later start would let a wait for a release escape the shift)."""
    import pyvrp

    n, m = inst.n_vehicles, inst.n_tasks
    size = n + 1 + m
    matrix = np.full((size, size), NO_ROUTE, dtype=np.int64)
    matrix[:n, n + 1:] = _units(inst.start)
    matrix[n + 1:, n + 1:] = _units(inst.between)
    matrix[:n + 1 + m, n] = 0
    np.fill_diagonal(matrix, 0)
    free_at, ready = _units(inst.free_at), _units(inst.ready())
    return pyvrp.ProblemData(
        [pyvrp.Location(0, 0) for _ in range(size)],
        [pyvrp.Client(location=n + 1 + k, service_duration=int(d), tw_early=int(r))
         for k, (d, r) in enumerate(zip(_units(inst.service), ready, strict=True))],
        [pyvrp.Depot(location=i) for i in range(n + 1)],
        [pyvrp.VehicleType(1, start_depot=i, end_depot=n, tw_early=int(free_at[i]),
                           start_late=int(free_at[i]), unit_distance_cost=0, unit_duration_cost=1)
         for i in range(n)],
        [matrix], [matrix])


def _within(data, shift_end: int):
    """``data`` with every route ending by ``shift_end`` (solver units)."""
    return data.replace(vehicle_types=[t.replace(shift_duration=max(0, shift_end - t.tw_early))
                                       for t in data.vehicle_types()])


def _search(data, neighbours, stop, seed: int, initial):
    """PyVRP's iterated local search from ``initial`` as ``pyvrp.solve`` runs it, with the granular
    ``neighbours`` given (computed once per instance: a shift does not change them)."""
    import pyvrp
    from pyvrp.search import LocalSearch, PerturbationManager

    params = pyvrp.SolveParams()
    search = LocalSearch(data, pyvrp.RandomNumberGenerator(seed=seed), neighbours,
                         PerturbationManager(params.perturbation))
    for op in params.operators:
        if op.supports(data):
            search.add_operator(op(data))
    penalties = pyvrp.PenaltyManager(params.penalty.midpoint_penalties(data), params.penalty)
    ils = pyvrp.IteratedLocalSearch(data, penalties, search, initial, params.ils)
    return ils.run(stop, False, False).best


def _makespan(inst: VrpInstance, start: list[list[int]], iterations: int, time_limit_s: float,
              seed: int) -> list[list[int]]:
    """Bisection over the shift end: the least at which PyVRP finds every route keeping it. Each probe
    asks only whether such a plan exists, so it stops at the first it finds (or after ``iterations``),
    warm-started from the best plan so far."""
    import pyvrp
    from pyvrp.search import compute_neighbours
    from pyvrp.stop import FirstFeasible, MaxIterations, MaxRuntime, MultipleCriteria

    best, deadline = start, time.perf_counter() + time_limit_s
    high = int(np.ceil(plan_cost(inst, best, "makespan") * SCALE))
    low = int(_lower_bound(inst) * SCALE)
    open_shift = _pyvrp_data(inst)
    neighbours = compute_neighbours(open_shift)
    while high - low > max(1, BISECTION_TOLERANCE * high) and time.perf_counter() < deadline:
        mid = (low + high) // 2
        data = _within(open_shift, mid)
        warm = pyvrp.Solution(data, [pyvrp.Route(data, r, i) for i, r in enumerate(best) if r])
        left = max(deadline - time.perf_counter(), 0.0)
        stop = MultipleCriteria([MaxIterations(iterations), MaxRuntime(left), FirstFeasible()])
        found = _search(data, neighbours, stop, seed, warm)
        if found.is_feasible():
            routes = [[] for _ in range(inst.n_vehicles)]
            for r in found.routes():
                routes[r.vehicle_type()] = [a.idx for a in r if a.is_client()]
            best = routes
            high = min(mid, int(np.ceil(plan_cost(inst, best, "makespan") * SCALE)))
        else:
            low = mid
    return best


#: OR-Tools: the local search moves tried (its insertion-based LNS moves cost seconds on 250 nodes)
MOVES = ("use_relocate", "use_exchange", "use_cross", "use_two_opt", "use_or_opt")


def ortools_model(inst: VrpInstance, terminal_weight: int = 1):
    """OR-Tools' routing model of ``inst``: each vehicle from its own start node to one sink, the arc cost
    the travel plus the service at the task left (solver units), and into the sink the instance's
    terminal cost times ``terminal_weight`` (the transit, which a time dimension reads, leaves it out).
    Returns the index manager, the model, the registered transit callback and the transit matrix."""
    from ortools.constraint_solver import pywrapcp

    n, m = inst.n_vehicles, inst.n_tasks
    sink, size = m + n, m + n + 1
    transit = np.full((size, size), NO_ROUTE, dtype=np.int64)
    service = _units(inst.service)
    transit[:m, :m] = np.minimum(_units(inst.between) + service[:, None], NO_ROUTE)
    transit[m:m + n, :m] = _units(inst.start)
    transit[:m, sink] = service
    transit[m:m + n, sink] = 0
    np.fill_diagonal(transit, 0)
    manager = pywrapcp.RoutingIndexManager(size, n, [m + i for i in range(n)], [sink] * n)
    routing = pywrapcp.RoutingModel(manager)
    cost = routing.RegisterTransitMatrix(transit.tolist())
    if inst.terminal is None:
        routing.SetArcCostEvaluatorOfAllVehicles(cost)
    else:
        arc_cost = transit.copy()
        ends = _units(np.asarray(inst.terminal, dtype=float)) * terminal_weight
        arc_cost[:m, sink] += ends[n:]
        arc_cost[m:m + n, sink] += ends[:n]
        routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(arc_cost.tolist()))
        for i in range(n):  # an empty route pays for where it leaves its vehicle too
            routing.SetVehicleUsedWhenEmpty(True, i)
    return manager, routing, cost, transit


def ortools_search(manager, routing, start: list[list[int]], solutions: int,
                   time_limit_s: float) -> list[list[int]] | None:
    """Guided local search with :data:`MOVES` from ``start``, at most ``solutions`` solutions and
    ``time_limit_s`` seconds: the routes found (tasks of the instance), or None."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    from ortools.util import optional_boolean_pb2

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    moves = params.local_search_operators
    for f in moves.DESCRIPTOR.fields:
        setattr(moves, f.name, optional_boolean_pb2.BOOL_TRUE if f.name in MOVES
                else optional_boolean_pb2.BOOL_FALSE)
    params.solution_limit = solutions
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    found = routing.SolveFromAssignmentWithParameters(
        routing.ReadAssignmentFromRoutes([[manager.NodeToIndex(k) for k in r] for r in start], True), params)
    if found is None:
        return None
    routes = []
    for i in range(routing.vehicles()):
        route, index = [], found.Value(routing.NextVar(routing.Start(i)))
        while not routing.IsEnd(index):
            route.append(manager.IndexToNode(index))
            index = found.Value(routing.NextVar(index))
        routes.append(route)
    return routes


def _completion(inst: VrpInstance, start: list[list[int]], solutions: int,
                time_limit_s: float) -> list[list[int]]:
    """Guided local search on the sum of arrival times (soft upper bounds of 0), ties by total work."""
    n, m = inst.n_vehicles, inst.n_tasks
    manager, routing, cost, transit = ortools_model(inst, terminal_weight=PRIMARY_WEIGHT)
    free_at, ready = _units(inst.free_at), _units(inst.ready())
    horizon = int(max(free_at.max(), ready.max(initial=0)) + min(transit.sum(), NO_ROUTE)) + 1
    # a vehicle may wait (slack) only where a release lies ahead
    routing.AddDimension(cost, 0 if inst.released else horizon, horizon, False, "time")
    clock = routing.GetDimensionOrDie("time")
    for i in range(n):
        clock.CumulVar(routing.Start(i)).SetValue(int(free_at[i]))
    for k in range(m):
        clock.CumulVar(manager.NodeToIndex(k)).SetMin(int(ready[k]))
        clock.SetCumulVarSoftUpperBound(manager.NodeToIndex(k), 0, PRIMARY_WEIGHT)
    routes = ortools_search(manager, routing, start, solutions, time_limit_s)
    return start if routes is None else routes


def load(objective: Objective) -> None:
    """Import the solver of ``objective`` now (PyVRP for makespan, OR-Tools for completion), so that
    the first :func:`solve` is not charged the import."""
    if objective == "makespan":
        import pyvrp.search
        import pyvrp.stop  # noqa: F401
    else:
        import ortools.constraint_solver.pywrapcp  # noqa: F401


def solve(inst: VrpInstance, objective: Objective, *, effort: int = 20, time_limit_s: float = 5.0,
          seed: int = 0, initial: list[list[int]] | None = None) -> tuple[list[list[int]], bool]:
    """A task sequence per vehicle covering every task, and whether the wall-clock limit stopped the
    search before its ``effort`` (PyVRP iterations per bisection probe, or OR-Tools solutions): then
    the plan depends on the machine's speed. ``initial`` (tasks of the instance only) is completed by
    :func:`append_greedily`. A task no vehicle can reach still gets a place; the caller leaves those
    out. Terminal costs need the ``completion`` objective (``ValueError`` otherwise: a makespan has no
    sum to add them to)."""
    if inst.terminal is not None and objective != "completion":
        raise ValueError("terminal costs need the completion objective")
    start = append_greedily(inst, initial)
    if inst.n_tasks == 0:
        return start, False
    began = time.perf_counter()
    if objective == "makespan":
        routes = _makespan(inst, start, effort, time_limit_s, seed)
    else:
        routes = _completion(inst, start, effort, time_limit_s)
    return routes, time.perf_counter() - began >= 0.98 * time_limit_s
