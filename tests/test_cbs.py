"""Conflict-based search: optimal against brute force, bounded mode, budget; hungarian-cbs end to end."""

import heapq
import itertools
from pathlib import Path

import numpy as np
import pytest

from allocation.cbs import conflict_based_search, conflicts, goal_distances, path_cost
from pgmarl_sumo.ablation import StudyConfig, run_study
from pgmarl_sumo.episode import run_episode
from pgmarl_sumo.grid import PAPER_MAP, GridMap, load_scenarios, random_map, sample_scenario
from pgmarl_sumo.moves import resolve
from pgmarl_sumo.policies import make_strategy

PP_FAILURES = Path(__file__).parent / "data" / "pp_failures.json"


def brute_force(moves: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> int | None:
    """Optimal sum of costs by Dijkstra over joint states (positions, goals visited); None: no plan."""
    k = starts.size
    visited = tuple(bool(g < 0 or g == s) for s, g in zip(starts, goals, strict=True))
    start = (tuple(int(s) for s in starts), visited)
    dist = {start: 0}
    heap = [(0, start)]
    while heap:
        d, (pos, seen) = heapq.heappop(heap)
        if d > dist[(pos, seen)]:
            continue
        if all(seen):
            return d
        for nxt in itertools.product(*(set(moves[p][moves[p] >= 0].tolist()) for p in pos)):
            if len(set(nxt)) < k or any(nxt[i] == pos[j] and nxt[j] == pos[i] and pos[i] != pos[j]
                                        for i in range(k) for j in range(i + 1, k)):
                continue
            cost = sum(1 if not s else int(n != p) for p, n, s in zip(pos, nxt, seen, strict=True))
            state = (nxt, tuple(s or n == g for s, n, g in zip(seen, nxt, goals, strict=True)))
            if d + cost < dist.get(state, 1 << 30):
                dist[state] = d + cost
                heapq.heappush(heap, (d + cost, state))
    return None


def tiny_instance(seed: int):
    """A solvable instance of 2–3 agents (some parked) on a map of at most 5×5 (4×4 for three
    agents) whose agents must interact (the optimum exceeds the sum of shortest paths), and its
    optimum."""
    rng = np.random.default_rng(seed)
    while True:
        k = int(rng.integers(2, 4))
        side = int(rng.integers(3, 8 - k))
        grid = GridMap(random_map((side, side), int(rng.integers(1, 4)), rng, max_len=side - 1))
        if grid.topology.largest_component().size < 2 * k + 2:
            continue
        s = sample_scenario(grid, k, k, rng)
        moves, starts, goals = grid.topology.move_table(), grid.nodes(s.agents), grid.nodes(s.tasks)
        goals[rng.random(k) < 0.3] = -1  # parked agents
        alone = goal_distances(moves, goals)[np.arange(k), starts].sum()
        best = brute_force(moves, starts, goals)
        if best is not None and best > alone:
            return moves, starts, goals, best


def assert_valid(moves: np.ndarray, starts: np.ndarray, goals: np.ndarray, paths: np.ndarray) -> None:
    """Paths start right, visit their goals, use legal moves and execute without a blocked move."""
    assert (paths[:, 0] == starts).all()
    for t in range(paths.shape[1] - 1):
        assert (moves[paths[:, t]] == paths[:, t + 1, None]).any(axis=1).all(), "not a move"
        res = resolve(paths[:, t], paths[:, t + 1], moves.shape[0])
        assert not res.agent_blocked.any()
    for p, g in zip(paths, goals, strict=True):
        assert g < 0 or (p == g).any()


@pytest.mark.parametrize("seed", range(25))
def test_cbs_sum_of_costs_is_the_brute_force_optimum(seed):
    moves, starts, goals, best = tiny_instance(seed)
    res = conflict_based_search(moves, starts, goals, horizon=30)
    assert res.status == "optimal"
    assert_valid(moves, starts, goals, res.paths)
    assert res.cost == best == sum(path_cost(p, g) for p, g in zip(res.paths, goals, strict=True))
    bounded = conflict_based_search(moves, starts, goals, horizon=30, weight=1.5)
    assert bounded.status == "bounded" and best <= bounded.cost <= 1.5 * best
    assert bounded.lower_bound <= best
    assert_valid(moves, starts, goals, bounded.paths)


def test_swap_in_a_corridor_uses_the_side_pocket():
    # two agents swap ends of a corridor with one pocket: one must wait in it
    grid = GridMap((".....", "##.##"))
    moves = grid.topology.move_table()
    starts, goals = grid.nodes(np.array([[0, 0], [0, 4]])), grid.nodes(np.array([[0, 4], [0, 0]]))
    res = conflict_based_search(moves, starts, goals, horizon=20)
    assert res.status == "optimal" and res.cost == brute_force(moves, starts, goals)
    assert_valid(moves, starts, goals, res.paths)
    assert conflicts(res.paths) == (0, None)


def test_agents_whose_own_shortest_paths_never_meet_keep_them():
    """At the root each agent breaks ties towards fewer conflicts with the agents planned before it;
    an agent not planned yet is nowhere (it once counted as parked at its start for the whole
    horizon, so agent 1 left its shortest path to avoid agent 2's start cell, which agent 2 had left
    long before)."""
    grid = GridMap(PAPER_MAP)
    moves = grid.topology.move_table()
    starts = grid.nodes(np.array([[1, 7], [2, 3], [4, 6]]))
    goals = grid.nodes(np.array([[1, 9], [4, 8], [6, 8]]))
    dist = goal_distances(moves, goals)
    alone = np.stack([conflict_based_search(moves, starts[[i]], goals[[i]], 20, dist=dist[[i]]).paths[0]
                      for i in range(3)])
    assert conflicts(alone)[0] == 0
    assert grid.nodes(np.array([[4, 6]]))[0] in alone[1]  # agent 1's own path crosses agent 2's start
    joint = conflict_based_search(moves, starts, goals, 20, dist=dist)
    np.testing.assert_array_equal(joint.paths, alone)


def test_infeasible_and_budget():
    grid = GridMap(("...",))
    moves = grid.topology.move_table()
    # a parked agent between an agent and its goal on a line: nobody can make room
    res = conflict_based_search(moves, grid.nodes(np.array([[0, 0], [0, 1]])),
                                np.array([grid.nodes(np.array([[0, 2]]))[0], -1]), horizon=4)
    assert res.status == "infeasible" and res.paths is None
    grid = GridMap((".....", "##.##"))
    moves = grid.topology.move_table()
    starts, goals = grid.nodes(np.array([[0, 0], [0, 4]])), grid.nodes(np.array([[0, 4], [0, 0]]))
    res = conflict_based_search(moves, starts, goals, horizon=20, max_nodes=1)
    assert res.status == "budget" and res.paths is None and res.nodes == 1
    with pytest.raises(ValueError, match="weight"):
        conflict_based_search(moves, starts, goals, horizon=20, weight=0.5)


def test_conflicts_finds_the_earliest():
    paths = np.array([[0, 1, 2], [2, 1, 0], [4, 2, 1]])
    n, first = conflicts(paths)
    assert first == ("vertex", 0, 1, 1, 1) and n == 2  # and agents 0, 2 swap between t = 1 and 2
    n, first = conflicts(np.array([[0, 1], [1, 0]]))
    assert (n, first) == (1, ("edge", 0, 1, 0, 1, 0))


def test_hungarian_cbs_solves_the_failures_of_prioritized_planning():
    scenarios = load_scenarios(PP_FAILURES)
    assert len(scenarios) >= 3
    cbs, pp = make_strategy("hungarian-cbs"), make_strategy("hungarian-pp")
    for i, s in enumerate(scenarios):
        g = GridMap(s.map)
        args = (g.topology, g.nodes(s.agents), g.nodes(s.tasks))
        assert not run_episode(pp, *args, np.random.default_rng(i)).success, f"scenario {i}"
        rec = run_episode(cbs, *args, np.random.default_rng(i))
        assert rec.success and rec.collisions == 0, f"scenario {i}"
        assert cbs.stats()["fallback_legs"] == 0


@pytest.mark.parametrize("side", [10, 15])
def test_hungarian_cbs_completes_random_maps_without_collisions(side):
    rng = np.random.default_rng(side)
    cbs = make_strategy("hungarian-cbs")
    for i in range(15):
        g = GridMap(random_map((side, side), side // 2, rng))
        s = sample_scenario(g, 3, 6, rng)
        args = (g.topology, g.nodes(s.agents), g.nodes(s.tasks))
        rec = run_episode(cbs, *args, np.random.default_rng(i), max_steps=20 * side)
        assert rec.success and rec.collisions == 0
        stats = cbs.stats()
        assert stats["fallback_legs"] == 0 and stats["legs"] >= 1 and stats["plan_s"] > 0


def test_ablation_and_paper_summaries_show_the_optimality_gap(tmp_path, short_paper_run):
    cfg = StudyConfig(variants=("paper",), seeds=1, episodes=20, tests=4,
                      references=("hungarian-bfs", "hungarian-cbs"))
    report = run_study(cfg)
    table = report.table().set_index("variant")
    rec = report.records
    cbs = rec[rec["variant"] == "hungarian-cbs"]
    bfs = rec[rec["variant"] == "hungarian-bfs"]
    want = bfs["makespan"].mean() / cbs["makespan"].mean()
    assert table.at["hungarian-bfs", "makespan_vs_hungarian-cbs"] == pytest.approx(want)
    assert (cbs["plan_s"] > 0).all() and cbs["legs"].min() >= 1 and bfs["plan_s"].isna().all()
    summary = report.summary()
    assert "steps ÷ hungarian-cbs" in summary and "makespan ÷ hungarian-cbs" in summary
    assert "plan ms" in summary
    paper, out = short_paper_run
    gap = paper.gap().set_index("strategy")
    assert set(gap.index) == {"greedy", "hungarian-bfs", "pgmarl", "hungarian-cbs", "pgmarl:no-learning"}
    ev = paper.eval[paper.eval["strategy"] == "hungarian-bfs"]
    ref = paper.reference[paper.reference["strategy"] == "hungarian-cbs"]
    want = ev["total_steps"].mean() / ref["total_steps"].mean()
    assert gap.at["hungarian-bfs", "steps ÷ hungarian-cbs"] == pytest.approx(want)
    assert "## Optimality gap" in (out / "summary.md").read_text()
    assert (out / "reference.csv").exists()
