"""Which solver plans the ``vrp`` row: PyVRP and OR-Tools on the project's own instances.

Instances: vehicles at seeded depots and tasks (30 s service) on a scenario's network, costs the
free-flow travel times between the points (``TurnRouter.point_costs``), every task known. Per
instance and objective every solver starts from the same earliest-end-first plan
(``append_greedily``, the ``greedy`` row); the table gives each solver's objective over the exact
optimum of the dynamic program (``exact_cost``) up to 8 tasks, else over the best any solver found,
and its solve seconds. Rows:

- ``pyvrp``: PyVRP's hybrid genetic search, bisection over the shift end (the makespan as
  ``allocation.vrp.solve`` states it); PyVRP cannot state a sum of completion times.
- ``ortools``: OR-Tools' guided local search, the makespan as a global span cost (its usual form),
  the completion sum as soft upper bounds of 0 on the arrival times (as ``solve`` states it).

    python benchmarks/bench_vrp.py                              # district10, irregular: 3/6, 3/8, 10/40
    python benchmarks/bench_vrp.py --city /tmp/city/city/city.sumocfg --sizes 3/8,10/40,50/200
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pgmarl_sumo.allocation import vrp
from pgmarl_sumo.allocation.vrp import VrpInstance, append_greedily, exact_cost, plan_cost
from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.rerouters import sumocfg_closures
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.tasks import sample_points, sample_tasks
from pgmarl_sumo.sumo_nets import resolve_scenario

EXACT_UP_TO = 8


def instances(scenario: str, fleet: int, tasks: int, count: int, seed: int) -> list[VrpInstance]:
    """``count`` seeded instances on ``scenario`` (its static closures applied)."""
    cfg = resolve_scenario(scenario)
    net = load_network(cfg)
    sumocfg_closures(cfg).validate(net).apply(net, 0.0)
    router = TurnRouter(net, "traveltime")
    topo, out = net.topology, []
    for child in np.random.SeedSequence(seed).spawn(count):
        rng = np.random.default_rng(child)
        todo = sample_tasks(net, tasks, rng)
        depots = sample_points(net, fleet, rng, exclude={t.edge for t in todo})
        arcs, pos = [topo.arc_index(t.edge) for t in todo], [t.pos for t in todo]
        start = router.point_costs([topo.arc_index(e) for e, _ in depots], [p for _, p in depots], arcs, pos)
        between = router.point_costs(arcs, pos, arcs, pos)
        np.fill_diagonal(between, 0.0)
        out.append(VrpInstance(start, between, np.array([t.service_s for t in todo]), np.zeros(fleet)))
    return out


def ortools_makespan(inst: VrpInstance, start: list[list[int]], solutions: int, limit_s: float):
    """OR-Tools with the makespan as a global span cost, from ``start``."""
    manager, routing, cost, transit = vrp.ortools_model(inst)
    routing.AddDimension(cost, 0, int(min(transit.sum(), vrp.NO_ROUTE)) + 1, True, "time")
    routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(vrp.PRIMARY_WEIGHT)
    return vrp.ortools_search(manager, routing, start, solutions, limit_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default="district10,irregular")
    ap.add_argument("--city", default="", help="a generated city's .sumocfg, added to the scenarios")
    ap.add_argument("--sizes", default="3/6,3/8,10/40", help="FLEET/TASKS,...")
    ap.add_argument("--instances", type=int, default=5, help="per scenario and size")
    ap.add_argument("--iterations", type=int, default=20, help="PyVRP iterations per bisection probe")
    ap.add_argument("--solutions", type=int, default=50, help="OR-Tools solutions")
    ap.add_argument("--limit", type=float, default=10.0, help="wall-clock limit per solve (s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    scenarios = [s for s in args.scenarios.split(",") if s] + ([args.city] if args.city else [])
    sizes = [tuple(map(int, s.split("/"))) for s in args.sizes.split(",")]
    print("2 shared cores; ratio: objective ÷ the exact optimum (≤ 8 tasks) or ÷ the best found; "
          "seconds per solve")
    print(f"{'scenario':<12} {'size':>7} {'objective':<10} {'solver':<8} {'ratio mean':>10} {'ratio max':>9} "
          f"{'s median':>8} {'s max':>7}")
    for scenario in scenarios:
        for fleet, tasks in sizes:
            cases = instances(scenario, fleet, tasks, args.instances, args.seed)
            for objective in ("makespan", "completion"):
                solvers = {"greedy": lambda inst, start: start,
                           "ortools": (lambda inst, start: ortools_makespan(inst, start, args.solutions,
                                                                            args.limit))
                           if objective == "makespan" else
                           (lambda inst, start: vrp._completion(inst, start, args.solutions, args.limit))}
                if objective == "makespan":
                    solvers["pyvrp"] = lambda inst, start: vrp._makespan(inst, start, args.iterations,
                                                                         args.limit, args.seed)
                costs = {s: [] for s in solvers}
                times = {s: [] for s in solvers}
                refs = []
                for inst in cases:
                    start = append_greedily(inst)
                    for name, run in solvers.items():
                        t0 = time.perf_counter()
                        routes = run(inst, start)
                        times[name].append(time.perf_counter() - t0)
                        assert sorted(sum(routes, [])) == list(range(tasks)), name
                        costs[name].append(plan_cost(inst, routes, objective))
                    refs.append(exact_cost(inst, objective) if tasks <= EXACT_UP_TO
                                else min(costs[s][-1] for s in solvers))
                for name in solvers:
                    ratio = np.array(costs[name]) / np.array(refs)
                    label = scenario.rsplit("/", 1)[-1].removesuffix(".sumocfg")
                    print(f"{label:<12} {fleet:>3}/{tasks:<3} {objective:<10} {name:<8} "
                          f"{ratio.mean():>10.3f} {ratio.max():>9.3f} {np.median(times[name]):>8.3f} "
                          f"{max(times[name]):>7.3f}")
                if objective == "completion":
                    print(f"{'':<20} {objective:<10} {'pyvrp':<8} cannot state a sum of completion times")


if __name__ == "__main__":
    main()
