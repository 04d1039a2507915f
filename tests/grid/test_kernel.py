"""The compiled training kernel gives the pure-Python reference's results, bit for bit."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.grid import kernel
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, random_map, sample_scenario
from pgmarl_sumo.grid.training import PoolSampler, train, train_python

PAPER = GridMap(PAPER_MAP)

CONFIGS = {
    "paper": (QConfig(), RewardConfig()),
    "next-hop+teammates+alpha-decay": (
        QConfig(state_kind="next-hop-sign", sensing="static+teammates", alpha_end=0.01),
        RewardConfig()),
    "shaping-ng": (QConfig(), RewardConfig(shaping="ng")),
    "shaping-none": (QConfig(), RewardConfig(shaping="none")),
    "shared-table": (QConfig(shared_table=True), RewardConfig()),
    "other-weights": (QConfig(gamma=0.9), RewardConfig(task=150.0, collision=-10.0, step=-0.3,
                                                      eta=0.7, gamma=0.9)),
}


def scenario_sampler(grid: GridMap, n_agents: int, n_tasks: int):
    def sampler(rng):
        s = sample_scenario(grid, n_agents, n_tasks, rng)
        return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

    return sampler


def assert_same_training(fast, ref):
    (q1, log1), (q2, log2) = fast, ref
    assert np.array_equal(q1, q2), f"Q-tables differ by up to {np.abs(q1 - q2).max()}"
    assert log1.equals(log2), "train logs differ"


def run_both(sampler, reference_sampler, n_agents, qcfg, rewards, seed=5):
    fast = train(sampler, n_agents, qcfg, rewards, np.random.default_rng(seed), progress=False)
    ref = train_python(reference_sampler, n_agents, qcfg, rewards, np.random.default_rng(seed),
                       progress=False)
    return fast, ref


@pytest.mark.parametrize("name", list(CONFIGS))
def test_compiled_training_equals_the_reference(name):
    qcfg, rewards = CONFIGS[name]
    qcfg = QConfig(**{**qcfg.__dict__, "episodes": 40})
    pool = PoolSampler.largest_component(PAPER.topology, 3, 6)
    fast, ref = run_both(pool, scenario_sampler(PAPER, 3, 6), 3, qcfg, rewards)
    assert_same_training(fast, ref)
    assert fast[1].success.any() and not fast[1].success.all(), "both outcomes exercised"
    per_episode = train(scenario_sampler(PAPER, 3, 6), 3, qcfg, rewards, np.random.default_rng(5),
                        progress=False)
    assert_same_training(per_episode, ref)


def test_compiled_equals_reference_on_fresh_maps_with_large_fleets():
    """New topology per episode; 9 agents: numpy's 8-way sums and tall Hungarian matrices."""
    def sampler(rng):
        grid = GridMap(random_map((12, 12), 4, rng))
        s = sample_scenario(grid, 9, 5, rng)
        return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

    qcfg = QConfig(episodes=8, max_steps=60, sensing="static+teammates")
    fast, ref = run_both(sampler, sampler, 9, qcfg, RewardConfig(shaping="ng"))
    assert_same_training(fast, ref)


def test_compiled_equals_reference_with_closures_and_a_sign_tolerance():
    """One-way closures (unreachable targets, infinite costs) and jittered coordinates."""
    base = GridMap(PAPER_MAP).topology
    rng = np.random.default_rng(1)
    topo = Topology(base.node_ids, base.xy + rng.uniform(-0.2, 0.2, base.xy.shape), base.arc_src,
                    base.arc_dst, base.arc_ids, base.arc_length, base.dir_arc, sign_tol=0.3)
    topo.close(rng.choice(topo.n_arcs, size=25, replace=False))
    pool = np.arange(topo.n_nodes)  # includes nodes that cannot reach every task
    qcfg = QConfig(episodes=30, max_steps=80)
    sampler = PoolSampler(topo, pool, 3, 6)
    for state_kind in ("target-sign", "next-hop-sign"):
        cfg = QConfig(**{**qcfg.__dict__, "state_kind": state_kind})
        fast, ref = run_both(sampler, sampler, 3, cfg, RewardConfig())
        assert_same_training(fast, ref)


def test_pool_sampler_draws_what_sample_scenario_draws():
    pool = PoolSampler.largest_component(PAPER.topology, 3, 6)
    ref = scenario_sampler(PAPER, 3, 6)
    r1, r2 = np.random.default_rng(4), np.random.default_rng(4)
    for _ in range(20):
        (_, a1, t1), (_, a2, t2) = pool(r1), ref(r2)
        assert a1.tolist() == a2.tolist() and t1.tolist() == t2.tolist()


@pytest.mark.parametrize("pop,size", [(88, 9), (10, 10), (10, 1), (500, 37), (3000, 200)])
def test_choice_reproduces_numpy(pop, size):
    r1, r2 = np.random.default_rng(pop), np.random.default_rng(pop)
    idx = np.empty(size, dtype=np.int64)
    hash_set = np.empty(1 << int(1.2 * size).bit_length(), dtype=np.int64)
    for _ in range(5):
        kernel._choice(r1, pop, idx, hash_set)
        assert idx.tolist() == r2.choice(pop, size=size, replace=False).tolist()
    assert r1.random() == r2.random(), "the streams stay in step"


def test_assignment_port_matches_scipy_including_ties():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        nr, nc = rng.integers(1, 8, 2)
        cost = rng.integers(0, rng.integers(1, 5), (nr, nc)).astype(float)
        rows, cols = linear_sum_assignment(cost)
        want = np.full(nr, -1)
        want[rows] = cols
        tall = nc < nr
        c = np.ascontiguousarray(cost.T if tall else cost)
        size = max(nr, nc)
        col4row = np.empty(size, dtype=np.int64)
        w = [np.empty(size) for _ in range(3)] + [np.empty(size, dtype=np.int64) for _ in range(2)]
        flags = [np.empty(size, dtype=bool) for _ in range(2)]
        kernel._lsa(c, col4row, *w, *flags, np.empty(size, dtype=np.int64))
        got = np.full(nr, -1)
        if tall:
            got[col4row[:nc]] = np.arange(nc)
        else:
            got = col4row[:nr]
        assert got.tolist() == want.tolist(), cost


@pytest.mark.parametrize("n", [0, 1, 3, 7, 8, 9, 17, 128, 129, 300, 1031])
def test_pairwise_sum_is_numpys(n):
    rng = np.random.default_rng(n)
    a = rng.normal(size=n) * 10.0 ** rng.integers(-3, 4, n)
    assert kernel._pairwise_sum(a) == a.sum()


def test_distance_table_follows_closures():
    topo = GridMap(("....",)).topology
    nodes = np.array([3])
    assert kernel.distance_table(topo, nodes)[0].tolist() == [3, 2, 1, 0]
    topo.close([topo.dir_arc[1, 3]])  # 1 -> 2 eastwards
    assert kernel.distance_table(topo, nodes)[0].tolist() == [np.inf, np.inf, 1, 0]


def test_large_topologies_take_fields_per_episode(monkeypatch):
    """Above MAX_TABLE_NODES no table is kept; a PoolSampler then runs episode by episode."""
    monkeypatch.setattr(kernel, "MAX_TABLE_NODES", 8)
    pool = PoolSampler.largest_component(PAPER.topology, 3, 6)
    assert not kernel.pool_supported(PAPER.topology, pool.pool, 9)
    qcfg = QConfig(episodes=15)
    fast, ref = run_both(pool, pool, 3, qcfg, RewardConfig())
    assert_same_training(fast, ref)


@pytest.mark.parametrize("state_kind", ["target-sign", "next-hop-sign"])
def test_compiled_equals_reference_on_a_sumo_network(state_kind):
    """The irregular district: one-way streets, arcs without a compass direction, sign tolerance."""
    from pgmarl_sumo import sumo_nets
    from pgmarl_sumo.sumo.adapter import load_network

    topo = load_network(sumo_nets.scenario_path("irregular")).topology
    pool = PoolSampler.largest_component(topo, 2, 3)
    qcfg = QConfig(episodes=30, state_kind=state_kind, sensing="static+teammates")
    fast, ref = run_both(pool, pool, 2, qcfg, RewardConfig())
    assert_same_training(fast, ref)
