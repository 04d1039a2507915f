"""Vehicle routing over open tasks: the solvers against the exact dynamic program."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pgmarl_sumo.allocation.vrp import (
    BISECTION_TOLERANCE,
    VrpInstance,
    append_greedily,
    exact_cost,
    plan_cost,
    solve,
)


def random_instance(rng: np.random.Generator, n: int, m: int) -> VrpInstance:
    points = rng.uniform(0, 1000, size=(n + m, 2))
    dist = np.linalg.norm(points[:, None] - points[None], axis=2) / 10  # 10 m/s
    return VrpInstance(dist[:n, n:], dist[n:, n:], rng.uniform(0, 60, m), rng.uniform(0, 50, n))


def brute_force(inst: VrpInstance, objective: str) -> float:
    """Every split of the tasks and every order."""
    n, m = inst.n_vehicles, inst.n_tasks
    best = np.inf
    for owner in itertools.product(range(n), repeat=m):
        routes = []
        for i in range(n):
            mine = [k for k in range(m) if owner[k] == i]
            routes.append(min((list(p) for p in itertools.permutations(mine)), default=[],
                              key=lambda r, i=i: plan_cost(VrpInstance(inst.start[i:i + 1], inst.between,
                                                                       inst.service, inst.free_at[i:i + 1]),
                                                           [r], objective)))
        best = min(best, plan_cost(inst, routes, objective))
    return best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("objective", ["makespan", "completion"])
def test_the_exact_program_equals_brute_force(seed, objective):
    rng = np.random.default_rng(seed)
    inst = random_instance(rng, int(rng.integers(1, 4)), int(rng.integers(1, 6)))
    assert exact_cost(inst, objective) == pytest.approx(brute_force(inst, objective))


@pytest.mark.parametrize("objective", ["makespan", "completion"])
def test_solve_reaches_the_exact_optimum_on_small_instances(objective):
    """Makespan (PyVRP, bisection) within its tolerance; completion (OR-Tools) within 2% on 20 instances;
    the earliest-end start alone is several per cent off on some."""
    rng = np.random.default_rng(0)
    worst, greedy_worst = 1.0, 1.0
    for _ in range(20):
        inst = random_instance(rng, int(rng.integers(1, 4)), int(rng.integers(1, 9)))
        routes, stopped = solve(inst, objective, effort=50)
        assert sorted(sum(routes, [])) == list(range(inst.n_tasks)) and not stopped
        exact = exact_cost(inst, objective)
        worst = max(worst, plan_cost(inst, routes, objective) / exact)
        greedy_worst = max(greedy_worst, plan_cost(inst, append_greedily(inst), objective) / exact)
    assert worst <= (1 + BISECTION_TOLERANCE if objective == "makespan" else 1.02) + 1e-9
    assert greedy_worst > 1.03  # the check has something to find


@pytest.mark.parametrize("objective", ["makespan", "completion"])
def test_a_solve_is_deterministic_for_a_seed_and_keeps_a_warm_start_it_cannot_improve(objective):
    inst = random_instance(np.random.default_rng(5), 4, 12)
    first, _ = solve(inst, objective, seed=3)
    assert solve(inst, objective, seed=3)[0] == first
    again, _ = solve(inst, objective, seed=3, initial=first)
    assert plan_cost(inst, again, objective) <= plan_cost(inst, first, objective) + 1e-6


def test_vehicles_free_later_and_unreachable_pairs_are_planned_round():
    start = np.array([[10.0, np.inf], [np.inf, 10.0]])  # each vehicle reaches one task only
    between = np.array([[0.0, np.inf], [np.inf, 0.0]])
    inst = VrpInstance(start, between, np.array([5.0, 5.0]), np.array([0.0, 100.0]))
    for objective in ("makespan", "completion"):
        routes, _ = solve(inst, objective)
        assert routes == [[0], [1]]
        assert plan_cost(inst, routes, "makespan") == pytest.approx(115.0)


def test_greedy_appends_where_a_service_ends_first():
    inst = VrpInstance(np.array([[1.0, 50.0], [40.0, 2.0]]), np.array([[0.0, 5.0], [5.0, 0.0]]),
                       np.array([1.0, 1.0]), np.zeros(2))
    assert append_greedily(inst) == [[0], [1]]
    assert append_greedily(inst, [[1], []]) == [[1], [0]]  # a kept plan, completed where it ends first


def soonest_first(inst: VrpInstance) -> list[list[int]]:
    """The greedy rule as stated: over every vehicle and left task, the service that would end first
    (the first vehicle, then the first task, among equals); the first left task when none is reachable."""
    routes, end, here = [[] for _ in range(inst.n_vehicles)], inst.free_at.astype(float).copy(), {}
    left, ready = list(range(inst.n_tasks)), inst.ready()
    while left:
        ends = [[max(end[i] + (inst.start[i, k] if i not in here else inst.between[here[i], k]), ready[k])
                 + inst.service[k] for k in left] for i in range(inst.n_vehicles)]
        i, j = divmod(int(np.argmin(ends)), len(left))
        if not np.isfinite(ends[i][j]):
            i, j = 0, 0
        routes[i].append(left[j])
        end[i], here[i] = ends[i][j], left.pop(j)
    return routes


def test_greedy_start_follows_its_rule_among_ties_and_unreachable_pairs():
    rng = np.random.default_rng(5)
    for trial in range(300):
        n, m = int(rng.integers(1, 5)), int(rng.integers(0, 10))
        start, between = rng.integers(0, 4, (n, m)).astype(float), rng.integers(0, 4, (m, m)).astype(float)
        if trial % 3 == 0:
            start[rng.random((n, m)) < 0.3], between[rng.random((m, m)) < 0.3] = np.inf, np.inf
        np.fill_diagonal(between, 0.0)
        release = rng.integers(0, 5, m).astype(float) if trial % 2 else None
        inst = VrpInstance(start, between, rng.integers(0, 3, m).astype(float),
                           rng.integers(0, 3, n).astype(float), release)
        assert append_greedily(inst) == soonest_first(inst)


def test_a_terminal_cost_changes_where_the_plan_leaves_its_vehicle():
    """One vehicle, two tasks on a line 0 — a — b: without terminal costs it serves a then b; leaving it
    at b costs more than the detour back, so it serves b first and ends at a."""
    start = np.array([[10.0, 20.0]])
    between = np.array([[0.0, 10.0], [10.0, 0.0]])
    plain = VrpInstance(start, between, np.zeros(2), np.zeros(1))
    assert solve(plain, "completion")[0] == [[0, 1]]
    costly_b = VrpInstance(start, between, np.zeros(2), np.zeros(1), terminal=np.array([0.0, 0.0, 100.0]))
    routes, _ = solve(costly_b, "completion")
    assert routes == [[1, 0]]
    assert plan_cost(costly_b, routes, "completion") == pytest.approx(20.0 + 30.0)
    assert plan_cost(costly_b, [[0, 1]], "completion") == pytest.approx(10.0 + 20.0 + 100.0)
    with pytest.raises(ValueError, match="completion"):
        solve(costly_b, "makespan")


def test_an_empty_route_pays_the_terminal_cost_of_its_vehicles_start():
    """Two vehicles, one task nearer vehicle 0; vehicle 1 standing where it is costs a lot, so it serves."""
    inst = VrpInstance(np.array([[10.0], [30.0]]), np.zeros((1, 1)), np.zeros(1), np.zeros(2))
    assert solve(inst, "completion")[0] == [[0], []]
    weighted = VrpInstance(inst.start, inst.between, inst.service, inst.free_at,
                           terminal=np.array([0.0, 100.0, 0.0]))
    assert solve(weighted, "completion")[0] == [[], [0]]
