"""Prioritized planning: conflict-free plans, optimal single-agent paths, hungarian-pp end to end."""

import numpy as np
import pytest

from pgmarl_sumo.allocation.prioritized import Reservations, plan_prioritized, space_time_path
from pgmarl_sumo.allocation.routing import distances_to
from pgmarl_sumo.grid.episode import run_episode
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, random_map, sample_scenario
from pgmarl_sumo.grid.moves import resolve
from pgmarl_sumo.grid.strategies import ALL_STRATEGIES, STRATEGY_NAMES, make_strategy


def execute(moves, paths):
    """Run a plan through the collision model; returns the agent collisions."""
    blocked = 0
    for t in range(paths.shape[1] - 1):
        here, nxt = paths[:, t], paths[:, t + 1]
        assert np.all((moves[here] == nxt[:, None]).any(axis=1)), "a step is not a move"
        res = resolve(here, nxt, moves.shape[0])
        blocked += int(res.agent_blocked.sum())
        np.testing.assert_array_equal(res.new_pos, nxt)
    return blocked


@pytest.mark.parametrize("seed", range(20))
def test_plans_execute_without_collisions(seed):
    rng = np.random.default_rng(seed)
    grid = GridMap(random_map((9, 9), 4, rng))
    moves = grid.topology.move_table()
    k = int(rng.integers(2, 8))
    s = sample_scenario(grid, k, k, rng)
    goals = grid.nodes(s.tasks)
    goals[rng.random(k) < 0.25] = -1  # idle agents
    plan = plan_prioritized(moves, grid.nodes(s.agents), goals, horizon=40,
                            order=rng.permutation(k))
    assert plan.paths.shape == (k, 41)
    assert execute(moves, plan.paths) == 0
    reached = plan.paths[:, -1] == goals
    assert (reached | plan.stuck | (goals < 0)).all()
    idle = goals < 0
    assert (plan.paths[idle] == plan.paths[idle, :1]).all(), "idle agents wait"


@pytest.mark.parametrize("seed", range(10))
def test_single_agent_plan_has_bfs_length(seed):
    rng = np.random.default_rng(seed)
    grid = GridMap(random_map((10, 10), 5, rng))
    s = sample_scenario(grid, 1, 1, rng)
    start, goal = grid.nodes(s.agents)[0], grid.nodes(s.tasks)[0]
    d = distances_to(grid.topology.graph(), np.array([goal]), unweighted=True)[0, start]
    moves = grid.topology.move_table()
    path = space_time_path(moves, int(start), int(goal), Reservations(moves.shape[0], 60))
    arrival = int(np.argmax(path == goal))
    assert arrival == d and (path[arrival:] == goal).all()


def test_agent_arrives_at_its_goal_only_after_an_earlier_agent_has_passed_it():
    grid = GridMap(("....", "...."))
    moves = grid.topology.move_table()
    # agent 0 crosses (0, 1) at t = 1; agent 1, one step from it, must arrive later
    plan = plan_prioritized(moves, grid.nodes(np.array([[0, 0], [1, 1]])),
                            grid.nodes(np.array([[0, 3], [0, 1]])), horizon=8)
    goal1 = grid.nodes(np.array([[0, 1]]))[0]
    assert not plan.stuck.any()
    assert int(np.argmax(plan.paths[0] == grid.nodes(np.array([[0, 3]]))[0])) == 3
    assert int(np.argmax(plan.paths[1] == goal1)) == 2
    assert execute(moves, plan.paths) == 0


def test_blocked_agent_is_stuck_and_waits():
    grid = GridMap(("...",))
    moves = grid.topology.move_table()
    # agent 1 is idle in the middle of a one-lane road: agent 0 cannot pass
    plan = plan_prioritized(moves, grid.nodes(np.array([[0, 0], [0, 1]])),
                            np.array([grid.nodes(np.array([[0, 2]]))[0], -1]), horizon=6)
    assert plan.stuck.tolist() == [True, False]
    assert (plan.paths == plan.paths[:, :1]).all()


def test_registry_knows_every_strategy():
    assert STRATEGY_NAMES == ("greedy", "hungarian-bfs", "pgmarl")
    for name in ALL_STRATEGIES:
        if "pgmarl" not in name:
            assert make_strategy(name).name == name
    with pytest.raises(KeyError, match="hungarian-pp"):
        make_strategy("nope")


def test_hungarian_pp_completes_every_scenario_without_collisions():
    grid = GridMap(PAPER_MAP)
    rng = np.random.default_rng(11)
    strategy = make_strategy("hungarian-pp")
    steps = []
    for i in range(40):
        s = sample_scenario(grid, 3, 6, rng)
        rec = run_episode(strategy, grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks),
                          np.random.default_rng(i))
        assert rec.success and rec.collisions == 0
        steps.append(rec.total_steps)
    assert 15 < np.mean(steps) < 40
