"""The PIBT shield: no conflict whatever the base wants, no deadlock in corridors and dead ends."""

import numpy as np
import pytest

from pgmarl_sumo.allocation.routing import distances_to
from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.grid.episode import run_episode
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, random_map, sample_scenario
from pgmarl_sumo.grid.moves import resolve
from pgmarl_sumo.grid.shield import Shielded, shield_step
from pgmarl_sumo.grid.strategies import HungarianBFS, make_strategy
from pgmarl_sumo.grid.strategy import Strategy


def assert_conflict_free(moves, pos, actions):
    intended = moves[pos, actions]
    assert (intended >= 0).all(), "a shielded move hits a barrier"
    res = resolve(pos, intended, moves.shape[0])
    assert not res.agent_blocked.any() and not res.static_blocked.any()
    np.testing.assert_array_equal(res.new_pos, intended)
    return res.new_pos


@pytest.mark.parametrize("seed", range(25))
def test_random_intents_on_random_maps_never_collide(seed):
    rng = np.random.default_rng(seed)
    grid = GridMap(random_map((8, 8), 4, rng))
    moves = grid.topology.move_table()
    s = sample_scenario(grid, int(rng.integers(2, 9)), 1, rng)
    pos = grid.nodes(s.agents)
    k = pos.size
    dist = distances_to(grid.topology.graph(), pos[rng.permutation(k)], unweighted=True)
    for _ in range(10):
        wish = rng.integers(0, 5, size=k)
        out = shield_step(moves, pos, wish, dist, rng.permutation(k).astype(float), rng)
        np.testing.assert_array_equal(out.vetoed, moves[pos, wish] < 0)
        assert not (out.yielded & out.vetoed).any()
        pos = assert_conflict_free(moves, pos, out.actions)


@pytest.mark.parametrize("seed", range(10))
def test_outcome_does_not_depend_on_agent_order(seed):
    rng = np.random.default_rng(seed)
    grid = GridMap(("......", "..#...", "......", "....#."))
    moves = grid.topology.move_table()
    k = 6
    pos = rng.choice(grid.topology.n_nodes, size=k, replace=False)
    dist = distances_to(grid.topology.graph(), rng.choice(grid.topology.n_nodes, k), unweighted=True)
    wish, prio = rng.integers(0, 5, size=k), rng.permutation(k).astype(float)
    perm = rng.permutation(k)
    a = shield_step(moves, pos, wish, dist, prio, np.random.default_rng(seed))
    b = shield_step(moves, pos[perm], wish[perm], dist[perm], prio[perm], np.random.default_rng(seed))
    np.testing.assert_array_equal(b.actions, a.actions[perm])


def test_head_on_into_an_occupied_node_yields_instead_of_colliding():
    grid = GridMap(("....",))
    moves = grid.topology.move_table()
    pos = grid.nodes(np.array([[0, 1], [0, 2]]))
    dist = distances_to(grid.topology.graph(), grid.nodes(np.array([[0, 3], [0, 0]])), unweighted=True)
    out = shield_step(moves, pos, np.array([3, 2]), dist, np.array([1.0, 0.0]),
                      np.random.default_rng(0))
    # agent 0 (higher priority) keeps its wish; agent 1 is pushed back east... which is
    # agent 0's target direction, so it retreats to (0, 3)
    assert out.actions.tolist() == [3, 3] and out.yielded.tolist() == [False, True]
    assert_conflict_free(moves, pos, out.actions)


def test_idle_agents_are_never_pushed():
    grid = GridMap(("...",))
    moves = grid.topology.move_table()
    pos = grid.nodes(np.array([[0, 0], [0, 1]]))
    dist = distances_to(grid.topology.graph(), grid.nodes(np.array([[0, 2], [0, 1]])), unweighted=True)
    out = shield_step(moves, pos, np.array([3, STAY]), dist, np.array([1.0, 0.0]),
                      np.random.default_rng(0), movable=np.array([True, False]))
    assert out.actions.tolist() == [STAY, STAY] and out.failed.tolist() == [True, False]


class GoalEnv:
    """Fixed goal per agent (MAPF-style; agents at their goal stay movable)."""

    def __init__(self, grid, starts, goals):
        self.topology = grid.topology
        self.pos = grid.nodes(np.array(starts))
        self.goals = grid.nodes(np.array(goals))
        self.targets = np.arange(self.pos.size)
        self.fields = distances_to(grid.topology.graph(), self.goals, unweighted=True)
        self.t = 0

    def target_nodes(self):
        return self.goals

    def target_fields(self):
        return self.fields

    def step(self, actions):
        moves = self.topology.move_table()
        self.pos = assert_conflict_free(moves, self.pos, actions)
        self.t += 1


def run_to_goals(grid, starts, goals, base: Strategy, seed: int, cap: int = 60) -> int:
    env = GoalEnv(grid, starts, goals)
    shield, rng = Shielded(base), np.random.default_rng(seed)
    while not (env.pos == env.goals).all():
        assert env.t < cap, f"no progress after {cap} steps: deadlock"
        env.step(shield.act(env, rng))
    return env.t


@pytest.mark.parametrize("seed", range(8))
def test_head_on_corridor_with_a_bay_resolves(seed):
    corridor = GridMap(("........", "###.####"))
    t = run_to_goals(corridor, [(0, 0), (0, 7)], [(0, 7), (0, 0)], HungarianBFS(), seed)
    assert t >= 9  # one of them had to step into the bay and back


@pytest.mark.parametrize("seed", range(8))
def test_swap_in_a_dead_end_resolves(seed):
    dead_end = GridMap(("......", "###...", "###..."))
    run_to_goals(dead_end, [(0, 0), (0, 1)], [(2, 5), (0, 0)], HungarianBFS(), seed)


@pytest.mark.parametrize("name", ["hungarian-bfs+shield", "greedy+shield"])
def test_shielded_strategies_never_collide_on_the_paper_map(name):
    grid = GridMap(PAPER_MAP)
    rng = np.random.default_rng(7)
    strategy = make_strategy(name)
    interventions = 0
    for i in range(15):
        s = sample_scenario(grid, 3, 6, rng)
        rec = run_episode(strategy, grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks),
                          np.random.default_rng(i))
        assert rec.collisions == 0
        interventions += strategy.vetoes + strategy.yields
    assert interventions > 0  # the base strategy did try moves the shield had to stop
    assert strategy.name == name


def test_shield_vetoes_moves_into_barriers():
    class IntoTheWall(Strategy):
        name = "wall"

        def act(self, env, rng):
            return np.zeros(env.pos.size, dtype=np.int64)  # always up

    grid = GridMap(PAPER_MAP)
    s = sample_scenario(grid, 3, 6, np.random.default_rng(0))
    shield = Shielded(IntoTheWall())
    rec = run_episode(shield, grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks),
                      np.random.default_rng(0), max_steps=30)
    assert rec.collisions == 0 and shield.vetoes > 0
