"""Fleet lower bounds: exact against brute force, and never above what an execution achieves."""

import itertools

import numpy as np
import pytest

from pgmarl_sumo.allocation.bounds import MAX_TASKS, fleet_bounds, walk_costs
from pgmarl_sumo.grid.episode import run_episode
from pgmarl_sumo.grid.maps import GridMap
from pgmarl_sumo.grid.strategies import make_strategy
from pgmarl_sumo.runs.ablation import PAPER_SETTING, scaled_setting


def brute_force(start: np.ndarray, between: np.ndarray) -> tuple[float, float]:
    """Every split of the tasks among the agents and every visiting order."""
    n_agents, m = start.shape
    best_sum = best_span = np.inf
    for owner in itertools.product(range(n_agents), repeat=m):
        walks = []
        for i in range(n_agents):
            mine = [k for k in range(m) if owner[k] == i]
            walk = 0.0 if not mine else min(
                start[i, p[0]] + sum(between[a, b] for a, b in itertools.pairwise(p))
                for p in itertools.permutations(mine))
            walks.append(walk)
        best_sum, best_span = min(best_sum, sum(walks)), min(best_span, max(walks))
    return best_sum, best_span


@pytest.mark.parametrize("seed", range(12))
def test_bounds_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    n_agents, m = int(rng.integers(1, 4)), int(rng.integers(1, 6))
    points = rng.integers(0, 9, size=(n_agents + m, 2))
    dist = np.abs(points[:, None] - points[None]).sum(axis=2).astype(float)
    dist[rng.random(dist.shape) < 0.1] = np.inf  # some one-way blockages
    np.fill_diagonal(dist, 0.0)
    start, between = dist[:n_agents, n_agents:], dist[n_agents:, n_agents:]
    assert fleet_bounds(start, between) == pytest.approx(brute_force(start, between))


def test_walks_of_single_tasks_are_the_start_distances():
    start = np.array([[3.0, 1.0, 4.0]])
    walks = walk_costs(start, np.zeros((3, 3)))
    assert walks[0, [1, 2, 4]].tolist() == [3.0, 1.0, 4.0]


def test_too_many_tasks_are_refused():
    m = MAX_TASKS + 1
    with pytest.raises(ValueError, match="at most"):
        walk_costs(np.zeros((1, m)), np.zeros((m, m)))


@pytest.mark.parametrize("setting", [PAPER_SETTING, scaled_setting(10)], ids=lambda s: s.name)
def test_no_execution_beats_the_bounds(setting):
    rng = np.random.default_rng(3)
    tight, ratios = 0, []
    for _ in range(8):
        s = setting.sample(rng)
        steps_bound, span_bound = s.bounds()
        g = GridMap(s.map)
        for name in ("hungarian-bfs", "hungarian-cbs", "greedy"):
            rec = run_episode(make_strategy(name), g.topology, g.nodes(s.agents), g.nodes(s.tasks),
                              np.random.default_rng(0), setting.max_steps)
            if rec.success:
                assert rec.total_steps >= steps_bound and rec.makespan >= span_bound
                tight += rec.makespan == span_bound
                ratios.append(rec.total_steps / steps_bound)
    # the bounds are informative, not just below everything: planners come close to them
    assert tight > 0 and np.median(ratios) < 1.5


def _timed_brute_force(start, between, service, release) -> float:
    """The least makespan over every split and visiting order, each service waiting for its release."""
    n_agents, m = start.shape
    best = np.inf
    for owner in itertools.product(range(n_agents), repeat=m):
        span = 0.0
        for i in range(n_agents):
            mine = [k for k in range(m) if owner[k] == i]
            walk = 0.0 if not mine else np.inf
            for p in itertools.permutations(mine) if mine else ():
                t = max(start[i, p[0]], release[p[0]]) + service[p[0]]
                for a, b in itertools.pairwise(p):
                    t = max(t + between[a, b], release[b]) + service[b]
                walk = min(walk, t)
            span = max(span, walk)
        best = min(best, span)
    return best


@pytest.mark.parametrize("seed", range(8))
def test_the_makespan_bound_with_services_and_releases_equals_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    n_agents, m = int(rng.integers(1, 4)), int(rng.integers(1, 6))
    points = rng.integers(0, 9, size=(n_agents + m, 2))
    dist = np.abs(points[:, None] - points[None]).sum(axis=2).astype(float)
    service, release = rng.integers(0, 4, m).astype(float), rng.integers(0, 12, m).astype(float)
    start, between = dist[:n_agents, n_agents:], dist[n_agents:, n_agents:]
    _, span = fleet_bounds(start, between, service, release)
    assert span == pytest.approx(_timed_brute_force(start, between, service, release))
