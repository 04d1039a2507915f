import itertools

import networkx as nx
import numpy as np
import pytest

from pgmarl_sumo.allocation.assignment import greedy_nearest, hungarian
from pgmarl_sumo.allocation.routing import distances_to
from pgmarl_sumo.grid.maps import GridMap, random_map


def brute_force_cost(cost: np.ndarray) -> tuple[int, float]:
    """(pairs assigned, their cost) of the best assignment, by enumeration.

    Best = most reachable pairs first, lowest cost second.
    """
    n, m = cost.shape
    best = (0, 0.0)
    for pick in itertools.product(range(-1, m), repeat=n):
        used = [j for j in pick if j >= 0]
        if len(set(used)) < len(used) or any(j >= 0 and np.isinf(cost[i, j]) for i, j in enumerate(pick)):
            continue
        total = sum(cost[i, j] for i, j in enumerate(pick) if j >= 0)
        if (len(used), -total) > (best[0], -best[1]):
            best = (len(used), total)
    return best


def assigned_cost(cost, pick):
    pairs = [(i, j) for i, j in enumerate(pick) if j >= 0]
    assert len({j for _, j in pairs}) == len(pairs), "a task was assigned twice"
    assert all(np.isfinite(cost[i, j]) for i, j in pairs), "an unreachable pair was assigned"
    return len(pairs), sum(cost[i, j] for i, j in pairs)


@pytest.mark.parametrize("seed", range(40))
def test_hungarian_equals_brute_force_with_unreachable_pairs(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 5, size=2)
    cost = rng.integers(0, 20, size=(n, m)).astype(float)
    cost[rng.random((n, m)) < 0.3] = np.inf
    count, total = assigned_cost(cost, hungarian(cost))
    best_count, best_total = brute_force_cost(cost)
    assert count == best_count
    assert total == pytest.approx(best_total)


def test_hungarian_all_unreachable_and_empty():
    assert hungarian(np.full((2, 3), np.inf)).tolist() == [-1, -1]
    assert hungarian(np.zeros((2, 0))).tolist() == [-1, -1]


def test_greedy_nearest_picks_row_minimum_and_may_share():
    cost = np.array([[3.0, 1.0], [2.0, 1.0], [np.inf, np.inf]])
    assert greedy_nearest(cost).tolist() == [1, 1, -1]


@pytest.mark.parametrize("seed", range(8))
def test_bfs_distances_equal_networkx_on_random_maps(seed):
    rng = np.random.default_rng(seed)
    grid = GridMap(random_map((9, 12), 5, rng))
    topo = grid.topology
    g = nx.DiGraph()
    g.add_nodes_from(range(topo.n_nodes))
    g.add_edges_from(zip(topo.arc_src.tolist(), topo.arc_dst.tolist(), strict=True))
    targets = rng.choice(topo.n_nodes, size=4, replace=False)
    dist = distances_to(topo.graph(), targets, unweighted=True)
    for k, t in enumerate(targets):
        ref = nx.shortest_path_length(g, target=int(t))
        expect = np.array([ref.get(v, np.inf) for v in range(topo.n_nodes)])
        np.testing.assert_array_equal(dist[k], expect)


def test_distances_to_rejects_bad_target():
    grid = GridMap(("...",))
    with pytest.raises(IndexError):
        distances_to(grid.topology.graph(), np.array([7]))
