"""The PettingZoo grid env: the library's own checkers (warnings are errors), SuperSuit, the extras."""

import warnings

import numpy as np
import pytest
import supersuit as ss
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from pgmarl_sumo.grid.env import GridFleetParallelEnv, env, parallel_env
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, Scenario

pytestmark = pytest.mark.filterwarnings("error")


def test_parallel_api():
    parallel_api_test(parallel_env(), num_cycles=300)


def test_aec_api():
    # State 0 (target down-left, nothing adjacent) is a valid PG-MARL state, which the checker's
    # all-zero heuristic cannot know: that one warning is allowed, every other one is an error.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Observation numpy array is all zeros")
        api_test(env(render_mode="ansi"), num_cycles=300)


def test_parallel_seed():
    parallel_seed_test(parallel_env, num_cycles=100)


def test_supersuit_vector_env_runs_whole_episodes():
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(parallel_env(max_steps=20)), 2,
                                num_cpus=0, base_class="gymnasium")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (6,) and obs.dtype == np.int64
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(50):  # the step cap of 20 forces episode ends and automatic resets
        obs, rewards, terms, truncs, _ = vec.step(rng.integers(0, 5, size=6))
        assert obs.shape == rewards.shape == (6,) and ((0 <= obs) & (obs < 144)).all()
        ends += int(np.logical_or(terms, truncs).sum())
    assert ends >= 12
    vec.close()


def test_observations_masks_state_and_render():
    e = parallel_env(map=("...", ".#.", "..."), n_agents=2, n_tasks=1, render_mode="rgb_array",
                     cell_px=4)
    scenario = Scenario(e.grid.rows, np.array([[0, 0], [2, 2]]), np.array([[0, 2]]))
    obs, infos = e.reset(options={"scenario": scenario})
    assert all(o.shape == () and o.dtype == e.observation_space(a).dtype == np.int64
               and e.observation_space(a).contains(o) for a, o in obs.items())
    # agent 0 at the top-left corner: up and left are blocked by the boundary
    assert infos["agent_0"]["action_mask"].tolist() == [0, 1, 0, 1, 1]
    assert infos["agent_0"]["action_mask"].dtype == np.int8
    state = e.state()
    assert state.shape == (4, 3, 3) and e.state_space.contains(state)
    assert state[0, 1, 1] == 1 and state[1, 0, 2] == 1 and state[2, 0, 0] == 1 and state[3, 2, 2] == 1
    frame = e.render()
    assert frame.shape == (12, 12, 3) and frame.dtype == np.uint8
    assert (frame[4:8, 4:8] != frame[0:4, 4:8]).any(), "barrier and free cells differ"
    e.render_mode = "ansi"
    assert e.render() == "0.*\n.#.\n..1"
    e.step({"agent_0": 3, "agent_1": 4})
    assert e.render() == ".0*\n.#.\n..1" and e.state()[2, 0, 1] == 1
    assert parallel_env().render() is None
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="human")


@pytest.mark.parametrize("bad", [-1, 5, 1.0, "up", True, None, np.array([1, 2])])
def test_invalid_actions_are_rejected(bad):
    e = parallel_env()
    e.reset(seed=0)
    with pytest.raises(ValueError, match="agent_1"):
        e.step({"agent_0": 4, "agent_1": bad, "agent_2": 4})
    assert e.fleet.t == 0, "a rejected step changes nothing"


def test_unknown_or_missing_agents_are_rejected_and_numpy_actions_accepted():
    e = parallel_env()
    e.reset(seed=0)
    with pytest.raises(ValueError, match="agent_9"):
        e.step({"agent_0": 4, "agent_1": 4, "agent_2": 4, "agent_9": 4})
    with pytest.raises(ValueError, match="no action for agent_2"):
        e.step({"agent_0": 4, "agent_1": 4})
    e.step({"agent_0": np.int64(4), "agent_1": np.array(4), "agent_2": np.int8(4)})
    assert e.fleet.t == 1


def test_reward_terms_and_termination():
    e = GridFleetParallelEnv(map=(".....",), n_agents=1, n_tasks=1)
    scenario = Scenario((".....",), np.array([[0, 0]]), np.array([[0, 1]]))
    e.reset(seed=0, options={"scenario": scenario})
    _, rewards, term, trunc, infos = e.step({"agent_0": 3})
    terms = infos["agent_0"]["reward_terms"]
    assert terms["task"] == 200.0 and terms["step"] == -0.5 and terms["shaping"] == 1.5
    assert rewards["agent_0"] == sum(terms.values())
    assert term["agent_0"] and not trunc["agent_0"] and e.agents == []
    assert e.step({}) == ({}, {}, {}, {}, {}), "stepping a finished episode is a no-op"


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


def test_parallel_api_local_grid():
    parallel_api_test(parallel_env(obs="local-grid", radius=2), num_cycles=300)


def test_parallel_seed_local_grid():
    parallel_seed_test(lambda: parallel_env(obs="local-grid"), num_cycles=100)


def test_local_grid_planes_are_the_world_around_each_agent():
    """Radius 1 on a 3×4 map: the outside counts as obstacle, the agent is not its own teammate, a task
    in the window is marked where it is, and a target beyond the window is clipped to its border."""
    e = parallel_env(map=("....", ".#..", "...."), n_agents=2, n_tasks=2, obs="local-grid", radius=1)
    scenario = Scenario(e.grid.rows, np.array([[0, 0], [1, 0]]), np.array([[0, 1], [2, 3]]))
    obs, _ = e.reset(options={"scenario": scenario})
    space = e.observation_space("agent_0")
    assert space.shape == (4, 3, 3) and space.dtype == np.float32
    assert all(space.contains(o) for o in obs.values())
    o0, o1 = obs["agent_0"], obs["agent_1"]
    np.testing.assert_array_equal(o0[0], [[1, 1, 1], [1, 0, 0], [1, 0, 1]])  # border and the barrier
    np.testing.assert_array_equal(o0[1], [[0, 0, 0], [0, 0, 0], [0, 1, 0]])  # agent_1 below, not itself
    np.testing.assert_array_equal(o0[2], [[0, 0, 0], [0, 0, 1], [0, 0, 0]])  # the task to its right
    targets = e.fleet.target_nodes()
    assert e.grid.cell_of_node[targets].tolist() == [[0, 1], [2, 3]]
    np.testing.assert_array_equal(o0[3], [[0, 0, 0], [0, 0, 1], [0, 0, 0]])  # its target: that task
    np.testing.assert_array_equal(o1[3], [[0, 0, 0], [0, 0, 0], [0, 0, 1]])  # (2, 3) clipped to the corner
    np.testing.assert_array_equal(o1[1], [[0, 1, 0], [0, 0, 0], [0, 0, 0]])  # agent_0 above it
    obs, *_ = e.step({"agent_0": 3, "agent_1": 4})  # agent_0 serves its task; targets are reassigned
    assert obs["agent_0"][2].sum() == 0 and e.fleet.remaining.tolist() == [False, True]
    assert e.state().shape == (4, 3, 4), "state() is the same global view"


@pytest.mark.parametrize(("kw", "match"), [({"obs": "grid"}, "obs must be"), ({"radius": 0}, "radius"),
                                           ({"radius": 1.5}, "radius")])
def test_bad_observation_options_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        parallel_env(**kw)
