"""The compiled evaluation (``run_episode``) gives the reference loop's records, draw for draw."""

import numpy as np
import pytest

from pgmarl_sumo.allocation.routing import distances_to
from pgmarl_sumo.core.observation import N_STATES, sign_actions
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import N_ACTIONS, Topology
from pgmarl_sumo.grid.episode import EpisodeRecord, run_episode, run_episode_python
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, random_map, sample_scenario
from pgmarl_sumo.grid.shield import Shielded
from pgmarl_sumo.grid.strategies import QPolicy, make_strategy
from pgmarl_sumo.grid.training import PoolSampler, train
from pgmarl_sumo.runs.ablation import LearnedPolicy

FIELDS = ("total_steps", "static_collisions", "agent_collisions", "makespan", "success", "decisions")


def tied_tables(n_tables: int, seed: int) -> np.ndarray:
    """Q-tables of a few integer values: many ties for the random tie-breaking."""
    return np.random.default_rng(seed).integers(0, 3, (n_tables, N_STATES, N_ACTIONS)).astype(float)


def trained_tables() -> np.ndarray:
    grid = GridMap(PAPER_MAP)
    pool = PoolSampler.largest_component(grid.topology, 3, 6)
    return train(pool, 3, QConfig(episodes=400), RewardConfig(), np.random.default_rng(0), progress=False)[0]


STRATEGIES = {
    "greedy": lambda: make_strategy("greedy"),
    "hungarian-bfs": lambda: make_strategy("hungarian-bfs"),
    "trained": lambda: QPolicy(trained_tables()),
    "tied-tables": lambda: QPolicy(tied_tables(9, 0)),
    "shared-table+next-hop+teammates": lambda: QPolicy(
        tied_tables(1, 1), QConfig(state_kind="next-hop-sign", sensing="static+teammates")),
    "no-learning control": lambda: QPolicy(np.eye(N_ACTIONS)[sign_actions()][None]),
    "first ties, never stay": lambda: LearnedPolicy(tied_tables(3, 2), tie_break="first", no_stay=True),
    "never stay": lambda: LearnedPolicy(tied_tables(3, 3), no_stay=True),
    "every-step targets": lambda: LearnedPolicy(trained_tables(), reassign="every-step"),
}


def assert_same_record(fast: EpisodeRecord, ref: EpisodeRecord, where: str) -> None:
    for f in FIELDS:
        assert getattr(fast, f) == getattr(ref, f), f"{where}: {f} {getattr(fast, f)} != {getattr(ref, f)}"
    for f in ("positions", "actions", "targets"):
        a, b = getattr(fast, f), getattr(ref, f)
        assert a.shape == b.shape and np.array_equal(a, b), f"{where}: {f} differ"


def compare(strategy, episodes) -> list[EpisodeRecord]:
    """Each ``(topology, agents, tasks, max_steps)`` both ways with the same seed; the records."""
    out = []
    for i, (topo, agents, tasks, max_steps) in enumerate(episodes):
        fast = run_episode(strategy, topo, agents, tasks, np.random.default_rng(i), max_steps)
        ref = run_episode_python(strategy, topo, agents, tasks, np.random.default_rng(i), max_steps)
        assert_same_record(fast, ref, f"episode {i}")
        out.append(fast)
    return out


def paper_episodes(n: int, n_agents: int = 3, n_tasks: int = 6):
    grid, rng = GridMap(PAPER_MAP), np.random.default_rng(3)
    for _ in range(n):
        s = sample_scenario(grid, n_agents, n_tasks, rng)
        yield grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks), 200


@pytest.mark.parametrize("name", list(STRATEGIES))
def test_compiled_episodes_equal_the_reference_on_the_paper_map(name):
    strategy = STRATEGIES[name]()
    assert strategy.kernel_args() is not None
    recs = compare(strategy, paper_episodes(25))
    assert all(r.decisions for r in recs)
    if name in ("greedy", "trained", "every-step targets"):
        assert {r.success for r in recs} == {True, False}, "both outcomes exercised"


@pytest.mark.parametrize("name", list(STRATEGIES))
def test_compiled_equals_reference_on_fresh_maps_with_large_fleets(name):
    """9 agents and 5 tasks (tall Hungarian matrices, idle agents), then 4 agents and 12 tasks."""
    rng = np.random.default_rng(7)
    episodes = []
    for n_agents, n_tasks in ((9, 5), (4, 12)):
        for _ in range(4):
            grid = GridMap(random_map((12, 12), 4, rng))
            s = sample_scenario(grid, n_agents, n_tasks, rng)
            episodes.append((grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks), 80))
    recs = compare(STRATEGIES[name](), episodes)
    if name != "no-learning control":  # the control's sign moves never met a teammate here
        assert any(r.agent_collisions for r in recs), "teammate conflicts exercised"


@pytest.mark.parametrize("name", list(STRATEGIES))
def test_compiled_equals_reference_with_closures_and_a_sign_tolerance(name):
    """One-way closures (some tasks unreachable for some agents) and jittered coordinates."""
    base = GridMap(PAPER_MAP).topology
    rng = np.random.default_rng(1)
    topo = Topology(base.node_ids, base.xy + rng.uniform(-0.2, 0.2, base.xy.shape), base.arc_src,
                    base.arc_dst, base.arc_ids, base.arc_length, base.dir_arc, sign_tol=0.3)
    topo.close(rng.choice(topo.n_arcs, size=60, replace=False))
    episodes = []
    for _ in range(12):
        nodes = rng.choice(topo.n_nodes, 9, replace=False)
        episodes.append((topo, nodes[:3], nodes[3:], 60))
    compare(STRATEGIES[name](), episodes)
    field = distances_to(topo.graph(), np.arange(topo.n_nodes), unweighted=True)
    assert any(np.isinf(field[tasks][:, agents]).any() for _, agents, tasks, _ in episodes), "unreachable"


def test_strategies_the_kernel_does_not_implement_run_in_python():
    q = tied_tables(3, 0)
    assert LearnedPolicy(q, back_off=True).kernel_args() is None
    assert LearnedPolicy(q, back_off=True, wary=True).kernel_args() is None
    assert LearnedPolicy(q, loop_breaker=4).kernel_args() is None
    assert Shielded(QPolicy(q)).kernel_args() is None
    assert make_strategy("hungarian-cbs").kernel_args() is None
    assert make_strategy("hungarian-pp").kernel_args() is None
    # a rule the kernel lacks (the loop breaker) changes the episode, and run_episode keeps it
    grid = GridMap(PAPER_MAP)
    s = sample_scenario(grid, 3, 6, np.random.default_rng(0))
    args = (grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks))
    ruled = run_episode(LearnedPolicy(q, loop_breaker=4), *args, np.random.default_rng(0))
    assert_same_record(ruled, run_episode_python(LearnedPolicy(q, loop_breaker=4), *args,
                                                 np.random.default_rng(0)), "loop breaker")
    assert not np.array_equal(ruled.actions, run_episode(QPolicy(q), *args, np.random.default_rng(0)).actions)


def test_the_ablation_rules_change_the_compiled_episode():
    """Each rule the kernel takes from LearnedPolicy is applied: without it the episode differs."""
    grid = GridMap(PAPER_MAP)
    s = sample_scenario(grid, 3, 6, np.random.default_rng(0))
    args = (grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks), np.random.default_rng(0))
    q = tied_tables(3, 0)
    plain = run_episode(LearnedPolicy(q), *args)
    assert LearnedPolicy(q).kernel_args() == {**QPolicy(q).kernel_args(), "first_ties": False,
                                              "no_stay": False, "every_step": False}
    for rule in ({"tie_break": "first"}, {"no_stay": True}):
        ruled = run_episode(LearnedPolicy(q, **rule), *args[:3], np.random.default_rng(0))
        assert not np.array_equal(ruled.actions, plain.actions), rule
    # every-step targets: the Hungarian assignment redone as the agents move; seen in the targets
    trained, differ = trained_tables(), 0
    for topo, agents, tasks, max_steps in paper_episodes(10):
        once, every = (run_episode(LearnedPolicy(trained, reassign=r), topo, agents, tasks,
                                   np.random.default_rng(0), max_steps)
                       for r in ("on-completion", "every-step"))
        differ += not np.array_equal(once.targets, every.targets)
    assert differ
