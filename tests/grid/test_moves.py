"""Each collision rule on a hand-built case, plus the invariants of moves.resolve."""

import numpy as np
import pytest

from pgmarl_sumo.core.topology import DOWN, LEFT, RIGHT, STAY, UP
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.maps import GridMap
from pgmarl_sumo.grid.moves import resolve

CORRIDOR = GridMap(("....", ".#..", "...."))


def env_at(grid, cells, tasks=((2, 3),)):
    env = FleetEnv(grid.topology)
    env.reset(grid.nodes(np.array(cells)), grid.nodes(np.array(tasks)))
    return env


def step(env, actions):
    return env.step(np.array(actions))


def test_barrier_is_a_static_collision():
    env = env_at(CORRIDOR, [(0, 1)])
    out = step(env, [DOWN])
    assert out.static_blocked.tolist() == [True] and not out.moved[0]
    assert env.static_collisions == 1 and env.total_steps == 0


def test_boundary_is_a_static_collision():
    env = env_at(CORRIDOR, [(0, 0)])
    out = step(env, [UP])
    assert out.static_blocked[0] and env.pos[0] == CORRIDOR.nodes([(0, 0)])[0]


def test_vertex_conflict_blocks_both_movers():
    env = env_at(CORRIDOR, [(0, 0), (0, 2)])
    out = step(env, [RIGHT, LEFT])
    assert out.agent_blocked.tolist() == [True, True]
    assert env.agent_collisions == 2 and env.total_steps == 0


def test_mover_into_a_staying_agent_is_blocked_and_the_stayer_is_not():
    env = env_at(CORRIDOR, [(0, 0), (0, 1)])
    out = step(env, [RIGHT, STAY])
    assert out.agent_blocked.tolist() == [True, False]


def test_swap_is_blocked():
    env = env_at(CORRIDOR, [(0, 0), (0, 1)])
    out = step(env, [RIGHT, LEFT])
    assert out.agent_blocked.tolist() == [True, True]


def test_cascade_blocks_the_follower_of_a_blocked_agent():
    # a(0,0) -> (0,1) follows b(0,1) -> (0,2), but b collides with c moving into (0,2) from (0,3).
    env = env_at(CORRIDOR, [(0, 0), (0, 1), (0, 3)])
    out = step(env, [RIGHT, RIGHT, LEFT])
    assert out.agent_blocked.tolist() == [True, True, True]
    assert env.agent_collisions == 3


def test_following_and_rotation_are_allowed():
    env = env_at(CORRIDOR, [(0, 0), (0, 1)])
    out = step(env, [RIGHT, RIGHT])
    assert out.moved.tolist() == [True, True] and env.total_steps == 2
    square = GridMap(("...", "..."))
    env = env_at(square, [(0, 0), (0, 1), (1, 1), (1, 0)], tasks=((0, 2),))
    out = step(env, [RIGHT, DOWN, LEFT, UP])
    assert out.moved.all() and not out.agent_blocked.any()


@pytest.mark.parametrize("seed", range(30))
def test_resolve_invariants_on_random_intents(seed):
    rng = np.random.default_rng(seed)
    grid = GridMap(("......", "..#...", "......", "....#."))
    moves = grid.topology.move_table()
    k = int(rng.integers(2, 8))
    pos = rng.choice(grid.topology.n_nodes, size=k, replace=False)
    intended = moves[pos, rng.integers(0, 5, size=k)]
    res = resolve(pos, intended, grid.topology.n_nodes)
    assert len(set(res.new_pos.tolist())) == k, "two agents share a node"
    for i in range(k):
        assert res.new_pos[i] in (pos[i], intended[i])
        for j in range(k):
            assert not (i != j and res.new_pos[i] == pos[j] and res.new_pos[j] == pos[i]), "swap"
    perm = rng.permutation(k)
    res_p = resolve(pos[perm], intended[perm], grid.topology.n_nodes)
    np.testing.assert_array_equal(res_p.new_pos, res.new_pos[perm])
    np.testing.assert_array_equal(res_p.agent_blocked, res.agent_blocked[perm])
    assert res.static_blocked.tolist() == (intended < 0).tolist()
