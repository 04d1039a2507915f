import numpy as np
from pettingzoo.test import parallel_api_test

from pgmarl_sumo.grid import PAPER_MAP, GridMap, Scenario
from pgmarl_sumo.pz_env import GridFleetParallelEnv


def test_parallel_api():
    parallel_api_test(GridFleetParallelEnv(), num_cycles=300)


def test_reward_terms_and_termination():
    env = GridFleetParallelEnv(map=(".....",), n_agents=1, n_tasks=1)
    scenario = Scenario((".....",), np.array([[0, 0]]), np.array([[0, 1]]))
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    _, rewards, term, trunc, infos = env.step({"agent_0": 3})
    terms = infos["agent_0"]["reward_terms"]
    assert terms["task"] == 200.0 and terms["step"] == -0.5 and terms["shaping"] == 1.5
    assert rewards["agent_0"] == sum(terms.values())
    assert term["agent_0"] and not trunc["agent_0"] and env.agents == []


def test_same_seed_same_observations():
    a, b = GridFleetParallelEnv(), GridFleetParallelEnv()
    assert a.reset(seed=5)[0] == b.reset(seed=5)[0]
    rng = np.random.default_rng(0)
    for _ in range(20):
        if not a.agents:
            break
        acts = {ag: int(rng.integers(0, 5)) for ag in a.agents}
        assert a.step(acts)[:4] == b.step(acts)[:4]
    a.reset(seed=5)
    c = GridFleetParallelEnv()
    c.reset(seed=6)
    assert a.fleet.pos.tolist() != c.fleet.pos.tolist(), "another seed must draw another scenario"
    grid = GridMap(PAPER_MAP)
    assert grid.topology.n_nodes == sum(r.count(".") for r in PAPER_MAP)
