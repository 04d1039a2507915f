"""Conflict-based search: optimal against brute force, bounded mode, budget; hungarian-cbs end to end."""

import heapq
import itertools
from pathlib import Path

import numpy as np
import pytest

from pgmarl_sumo.allocation.cbs import (
    _Constraints,
    _space_time_search,
    conflict_based_search,
    conflicts,
    goal_distances,
    path_cost,
)
from pgmarl_sumo.grid.episode import run_episode
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, load_scenarios, random_map, sample_scenario
from pgmarl_sumo.grid.moves import resolve
from pgmarl_sumo.grid.planned import HungarianCBS
from pgmarl_sumo.grid.strategies import make_strategy
from pgmarl_sumo.runs.ablation import StudyConfig, run_study

PP_FAILURES = Path(__file__).parent / "data" / "pp_failures.json"


def brute_force(moves: np.ndarray, starts: np.ndarray, goals: np.ndarray, leave: bool = False) -> int | None:
    """Optimal sum of costs by Dijkstra over joint states (positions, goals visited); None: no plan.
    With ``leave`` an agent that has visited its goal is gone the step after (position -1)."""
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
        gone = [leave and s and g >= 0 for s, g in zip(seen, goals, strict=True)]
        options = ({-1} if out else set(moves[p][moves[p] >= 0].tolist())
                   for p, out in zip(pos, gone, strict=True))
        for nxt in itertools.product(*options):
            here = [n for n in nxt if n >= 0]
            if len(set(here)) < len(here) or any(
                    nxt[i] == pos[j] and nxt[j] == pos[i] and pos[i] != pos[j] and min(nxt[i], nxt[j]) >= 0
                    for i in range(k) for j in range(i + 1, k)):
                continue
            cost = sum(1 if not s else int(n != p and n >= 0) for p, n, s in zip(pos, nxt, seen, strict=True))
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
    """Paths start right, visit their goals, use legal moves and execute without a blocked move; an
    agent gone (-1) left from its goal and stays gone."""
    assert (paths[:, 0] == starts).all()
    for t in range(paths.shape[1] - 1):
        left = (paths[:, t] >= 0) & (paths[:, t + 1] < 0)
        assert (paths[left, t] == goals[left]).all() and (paths[paths[:, t] < 0, t + 1] < 0).all()
        on = paths[:, t + 1] >= 0
        assert (moves[paths[on, t]] == paths[on, t + 1, None]).any(axis=1).all(), "not a move"
        res = resolve(paths[on, t], paths[on, t + 1], moves.shape[0])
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


@pytest.mark.parametrize("seed", range(12))
def test_leaving_at_the_goal_is_the_brute_force_optimum_and_tie_costs_keep_it(seed):
    moves, starts, goals, _ = tiny_instance(seed)
    best = brute_force(moves, starts, goals, leave=True)
    res = conflict_based_search(moves, starts, goals, horizon=30, leave_at_goal=True)
    assert res.status == "optimal" and res.cost == best
    assert_valid(moves, starts, goals, res.paths)
    tied = conflict_based_search(moves, starts, goals, horizon=30, leave_at_goal=True,
                                 tie_cost=np.random.default_rng(seed).integers(0, 5, moves.shape[0]))
    assert tied.cost == best  # a tie-break never costs anything
    assert_valid(moves, starts, goals, tied.paths)


def test_an_agent_that_leaves_its_goal_frees_the_corridor():
    # 0-1-2-3 in a row: agent 0 goes 1 → 2; agent 1 goes 0 → 3 through 2, where agent 0 would stay
    moves = np.array([[-1, -1, -1, 1, 0], [-1, -1, 0, 2, 1], [-1, -1, 1, 3, 2], [-1, -1, 2, -1, 3]])
    starts, goals = np.array([1, 0]), np.array([2, 3])
    assert conflict_based_search(moves, starts, goals, horizon=8, max_nodes=200).paths is None
    res = conflict_based_search(moves, starts, goals, horizon=8, leave_at_goal=True)
    assert res.status == "optimal" and res.cost == 1 + 3
    assert res.paths.tolist() == [[1, 2] + [-1] * 7, [0, 1, 2, 3] + [-1] * 5]
    assert conflicts(res.paths) == (0, None)


def test_a_leaving_agent_ignores_constraints_on_its_goal_after_it_left():
    moves = np.array([[-1, -1, -1, 1, 0], [-1, -1, 0, 2, 1], [-1, -1, 1, 3, 2], [-1, -1, 2, -1, 3]])
    later = _Constraints(frozenset({(3, 2)}), frozenset())  # not on node 2 at t = 3
    dist = goal_distances(moves, np.array([2]))[0]
    path, cost, _ = _space_time_search(moves, 1, 2, dist, 8, later, leaves=True)
    assert cost == 1 and path.tolist() == [1, 2] + [-1] * 7
    path, cost, _ = _space_time_search(moves, 1, 2, dist, 8, later)
    assert cost == 2 and path[3] != 2  # one that stays must step off (a visited goal holds nobody)


def test_tie_costs_pick_among_equally_short_paths():
    grid = GridMap(("...", "...", "..."))
    moves = grid.topology.move_table()
    starts, goals = grid.nodes(np.array([[0, 0]])), grid.nodes(np.array([[2, 2]]))
    for cell in ([0, 2], [2, 0], [1, 1]):
        tie = np.full(moves.shape[0], 5)
        tie[grid.nodes(np.array([cell]))] = 0
        res = conflict_based_search(moves, starts, goals, horizon=6, tie_cost=tie)
        assert res.cost == 4 and grid.nodes(np.array([cell]))[0] in res.paths[0]


def test_hungarian_cbs_tie_cost_points_at_open_tasks_nobody_holds():
    grid = GridMap(("....",))
    env = make_strategy("hungarian-cbs").make_env(grid.topology, 50)
    env.reset(grid.nodes(np.array([[0, 0]])), grid.nodes(np.array([[0, 1], [0, 3]])))
    assert env.target_nodes().tolist() == grid.nodes(np.array([[0, 1]])).tolist()
    assert HungarianCBS.tie_cost(env).tolist() == [3, 0, 1, 0]  # hops to the unheld task; 0 on tasks


@pytest.mark.parametrize("seed", [0, 1])
def test_hungarian_cbs_tie_breaks_lower_the_sum_of_costs(seed):
    """Leaving at the goal and the tie cost are what give hungarian-cbs the lowest sum of costs:
    without them it does no better than the shielded hungarian-bfs on these draws."""
    rng = np.random.default_rng(seed)
    total = {"shield": 0, "plain": 0, "cbs": 0}
    for i in range(40):
        grid = GridMap(random_map((10, 10), 7, rng))
        s = sample_scenario(grid, 3, 6, rng)
        for name, strategy in (("shield", make_strategy("hungarian-bfs+shield")),
                               ("plain", HungarianCBS(leave_at_goal=False, near_tasks=False)),
                               ("cbs", HungarianCBS())):
            total[name] += run_episode(strategy, grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks),
                                       np.random.default_rng(i)).decisions
    assert total["cbs"] < total["plain"] and total["cbs"] < total["shield"]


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
    assert set(gap.index) == {"greedy", "hungarian-bfs", "pgmarl", "hungarian-cbs", "vrp-cbs",
                              "pgmarl:no-learning"}
    ev = paper.eval[paper.eval["strategy"] == "hungarian-bfs"]
    ref = paper.reference[paper.reference["strategy"] == "hungarian-cbs"]
    want = ev["total_steps"].mean() / ref["total_steps"].mean()
    assert gap.at["hungarian-bfs", "steps ÷ hungarian-cbs"] == pytest.approx(want)
    assert "## Optimality gap" in (out / "summary.md").read_text()
    assert (out / "reference.csv").exists()


def test_vrp_cbs_reaches_the_makespan_bound_where_hungarian_cbs_does_not():
    """On the paper's map the sequence plan's targets give the exact makespan bound in every one of 12
    sampled scenarios; the one-task-at-a-time Hungarian targets miss it in some."""
    grid = GridMap(PAPER_MAP)
    rng = np.random.default_rng(0)
    worse = 0
    for i in range(12):
        s = sample_scenario(grid, 3, 6, rng)
        bound = s.bounds()[1]
        spans = {name: run_episode(make_strategy(name), grid.topology, grid.nodes(s.agents),
                                   grid.nodes(s.tasks), np.random.default_rng(i), 200).metrics()["makespan"]
                 for name in ("vrp-cbs", "hungarian-cbs")}
        assert spans["vrp-cbs"] == bound
        worse += spans["hungarian-cbs"] > bound
    assert worse > 0
