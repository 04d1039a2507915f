"""The Q-update and both shaping forms on hand-computed transitions."""

import numpy as np
import pytest

from pgmarl_sumo.fleet import FleetEnv
from pgmarl_sumo.grid import GridMap
from pgmarl_sumo.observation import encode
from pgmarl_sumo.qlearning import QConfig, q_update
from pgmarl_sumo.rewards import RewardConfig, reward_terms, total_reward
from pgmarl_sumo.topology import LEFT, RIGHT, UP

LINE = GridMap((".....",))


def test_q_update_matches_hand_computation():
    q = np.zeros((2, 144, 5))
    q[0, 7] = [1.0, 4.0, -2.0, 0.0, 0.5]
    q[0, 3, 2] = 10.0
    q_update(q, np.array([0]), np.array([3]), np.array([2]), np.array([-0.5]),
             np.array([7]), np.array([False]), alpha=0.1, gamma=0.95)
    assert q[0, 3, 2] == pytest.approx(10.0 + 0.1 * (-0.5 + 0.95 * 4.0 - 10.0))
    q_update(q, np.array([1]), np.array([3]), np.array([2]), np.array([200.0]),
             np.array([7]), np.array([True]), alpha=0.1, gamma=0.95)
    assert q[1, 3, 2] == pytest.approx(20.0), "no bootstrap through a terminal transition"


def one_step(shaping, action, start=(0, 0), task=(0, 3)):
    env = FleetEnv(LINE.topology)
    env.reset(LINE.nodes([start]), LINE.nodes([task]))
    out = env.step(np.array([action]))
    return reward_terms(RewardConfig(shaping=shaping), out), out


def test_paper_shaping_forward_move():
    terms, out = one_step("paper", RIGHT)
    assert (out.dist_before[0], out.dist_after[0]) == (3.0, 2.0)
    assert terms["shaping"][0] == pytest.approx(1.5 * (3 - 2))
    assert total_reward(terms)[0] == pytest.approx(-0.5 + 1.5)


def test_ng_shaping_forward_and_blocked_moves():
    terms, _ = one_step("ng", RIGHT)
    assert terms["shaping"][0] == pytest.approx(1.5 * (3 - 0.95 * 2))
    terms, out = one_step("ng", UP)  # boundary: stays at d = 3, collides
    assert out.static_blocked[0]
    assert terms["shaping"][0] == pytest.approx(1.5 * (3 - 0.95 * 3))
    assert terms["collision"][0] == -15.0
    terms, _ = one_step("paper", LEFT)
    assert terms["shaping"][0] == 0.0 and terms["collision"][0] == -15.0


def test_reaching_the_target_uses_terminal_potential_zero():
    terms, out = one_step("ng", RIGHT, start=(0, 2), task=(0, 3))
    assert out.reached_target[0] and out.dist_after[0] == 0.0
    assert terms["task"][0] == 200.0
    assert terms["shaping"][0] == pytest.approx(1.5 * 1.0)


def test_target_completed_by_another_is_not_charged_the_jump():
    env = FleetEnv(LINE.topology)
    # Hungarian: agent 0 (col 0) -> task col 1, agent 1 (col 2) -> task col 4 (cost 1 + 2).
    env.reset(LINE.nodes([(0, 0), (0, 2)]), LINE.nodes([(0, 1), (0, 4)]))
    assert env.target_nodes().tolist() == LINE.nodes([(0, 1), (0, 4)]).tolist()
    out = env.step(np.array([4, LEFT]))  # agent 1 steps onto agent 0's task
    terms = reward_terms(RewardConfig(shaping="paper"), out)
    assert out.completed.tolist() == [0, 1] and not out.reached_target.any()
    assert terms["shaping"][0] == 0.0, "agent 0's shaping uses its old target, no jump"
    assert env.target_nodes().tolist() == [-1, LINE.nodes([(0, 4)])[0]], "the closer agent takes it"


def test_epsilon_schedule_is_linear_from_start_to_end():
    cfg = QConfig(episodes=11)
    assert cfg.epsilon(0) == pytest.approx(0.9)
    assert cfg.epsilon(10) == pytest.approx(0.05)
    assert cfg.epsilon(5) == pytest.approx(0.475)


def test_observation_encodes_signs_and_bits():
    grid = GridMap(("...", ".#.", "..."))
    topo = grid.topology
    node = grid.nodes([(0, 1)])  # top middle: up blocked (boundary), down blocked (barrier)
    target = grid.nodes([(2, 2)])
    s = encode(topo, node, target, np.zeros((1, topo.n_nodes)))
    sx, sy = 1, -1  # east and south of the agent
    assert s[0] == ((sx + 1) * 3 + (sy + 1)) * 16 + 0b0011
    mates = encode(topo, grid.nodes([(0, 1), (0, 2)]), np.array([-1, -1]),
                   np.zeros((2, topo.n_nodes)), sensing="static+teammates")
    assert mates[0] == (1 * 3 + 1) * 16 + (0b0011 | 0b1000)
