"""Release times in vehicle routing: a vehicle that comes early waits; the solvers plan the waits."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pgmarl_sumo.allocation.vrp import BISECTION_TOLERANCE, VrpInstance, exact_cost, plan_cost, solve


def released_instance(rng: np.random.Generator, n: int, m: int) -> VrpInstance:
    points = rng.uniform(0, 1000, size=(n + m, 2))
    dist = np.linalg.norm(points[:, None] - points[None], axis=2) / 10
    return VrpInstance(dist[:n, n:], dist[n:, n:], rng.uniform(0, 60, m), np.zeros(n), rng.uniform(0, 400, m))


def brute_force(inst: VrpInstance, objective: str) -> float:
    """Every split of the tasks and every order of each vehicle's share (the objectives add or take the
    maximum over vehicles, so each share's best order is found alone)."""
    n, m = inst.n_vehicles, inst.n_tasks
    best = np.inf
    for owner in itertools.product(range(n), repeat=m):
        routes = []
        for i in range(n):
            mine = [k for k in range(m) if owner[k] == i]
            alone = VrpInstance(inst.start[i:i + 1], inst.between, inst.service, inst.free_at[i:i + 1],
                                inst.release)
            routes.append(min((list(p) for p in itertools.permutations(mine)), default=[],
                              key=lambda r, alone=alone: plan_cost(alone, [r], objective)))
        best = min(best, plan_cost(inst, routes, objective))
    return best


def test_a_vehicle_that_comes_before_the_release_waits_for_it():
    inst = VrpInstance(np.array([[10.0, 20.0]]), np.array([[0.0, 5.0], [5.0, 0.0]]), np.array([3.0, 3.0]),
                       np.zeros(1), np.array([50.0, 0.0]))
    assert plan_cost(inst, [[0, 1]], "completion") == pytest.approx(53.0 + 61.0)
    assert plan_cost(inst, [[1, 0]], "makespan") == pytest.approx(53.0)  # 23, then 28 < 50: waits
    with pytest.raises(ValueError, match="release"):
        exact_cost(inst, "makespan")


@pytest.mark.parametrize("objective", ["makespan", "completion"])
def test_solve_plans_the_waits_as_brute_force_does(objective):
    """On small instances whose releases matter, within the makespan bisection's tolerance or 2% (the
    completion search); a plan that ignores the releases is worse on some."""
    rng = np.random.default_rng(0)
    worst, blind_worst = 1.0, 1.0
    for _ in range(12):
        inst = released_instance(rng, int(rng.integers(1, 3)), int(rng.integers(2, 6)))
        routes, stopped = solve(inst, objective, effort=50)
        assert sorted(sum(routes, [])) == list(range(inst.n_tasks)) and not stopped
        best = brute_force(inst, objective)
        worst = max(worst, plan_cost(inst, routes, objective) / best)
        blind = VrpInstance(inst.start, inst.between, inst.service, inst.free_at)
        blind_plan = solve(blind, objective, effort=50)[0]
        blind_worst = max(blind_worst, plan_cost(inst, blind_plan, objective) / best)
    assert worst <= (1 + BISECTION_TOLERANCE if objective == "makespan" else 1.02) + 1e-9
    assert blind_worst > 1.05  # the releases change the best plan: the check has something to find


def test_releases_at_or_before_now_change_nothing():
    inst = released_instance(np.random.default_rng(3), 2, 5)
    now = VrpInstance(inst.start, inst.between, inst.service, inst.free_at, np.zeros(5))
    plain = VrpInstance(inst.start, inst.between, inst.service, inst.free_at)
    assert now.released and plain.released and not inst.released
    for objective in ("makespan", "completion"):
        assert solve(now, objective, seed=1)[0] == solve(plain, objective, seed=1)[0]
