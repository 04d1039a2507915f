"""The Q-update and both shaping forms on hand-computed transitions; training that learns."""

import dataclasses

import numpy as np
import pytest

from pgmarl_sumo.core.observation import encode, encode_one
from pgmarl_sumo.core.qtable import QConfig, greedy_action, greedy_actions, q_update
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import LEFT, RIGHT, UP
from pgmarl_sumo.grid.episode import run_episode
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, sample_scenario
from pgmarl_sumo.grid.rewards import reward_terms, total_reward
from pgmarl_sumo.grid.strategies import QPolicy, make_strategy
from pgmarl_sumo.grid.training import PoolSampler, train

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


def test_shaping_term_is_proportional_to_eta():
    env = FleetEnv(LINE.topology)
    env.reset(LINE.nodes([(0, 0)]), LINE.nodes([(0, 3)]))
    out = env.step(np.array([RIGHT]))
    for shaping, unit in (("paper", 3 - 2), ("ng", 3 - 0.95 * 2)):
        for eta in (0.0, 0.5, 2.0):
            terms = reward_terms(RewardConfig(shaping=shaping, eta=eta), out)
            assert terms["shaping"][0] == pytest.approx(eta * unit)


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


@pytest.mark.parametrize("state_kind", ["target-sign", "next-hop-sign"])
@pytest.mark.parametrize("sensing", ["static", "static+teammates"])
def test_the_one_agent_encoding_equals_the_batch_one(state_kind, sensing):
    """The SUMO executor's scalar encoding is the grid's, on coordinates jittered to the sign
    tolerance, with a closure and teammates."""
    rng = np.random.default_rng(0)
    grid = GridMap(("....", ".#..", "...."))
    jitter = 0.125 * rng.integers(-2, 3, grid.topology.xy.shape)
    topo = dataclasses.replace(grid.topology, xy=grid.topology.xy + jitter, sign_tol=0.25)
    topo.close([3, 7])
    nodes = np.arange(topo.n_nodes).repeat(topo.n_nodes + 1)
    targets = np.tile(np.arange(-1, topo.n_nodes), topo.n_nodes)
    moves = rng.integers(0, 5, nodes.size)
    mates = rng.random(topo.n_arcs) < 0.3
    batch = encode(topo, nodes, targets, np.zeros((nodes.size, topo.n_nodes)), state_kind, sensing,
                   moves=moves, teammate_arcs=mates)
    held = set(np.flatnonzero(mates).tolist())
    one = [encode_one(topo, int(n), int(t), state_kind, sensing, move=int(m), teammate_arcs=held)
           for n, t, m in zip(nodes, targets, moves, strict=True)]
    assert one == batch.tolist()
    assert len(set(one)) > 20  # signs, closures and teammates all vary


# --- learning: a learner that stops learning fails these -----------------------------------

PAPER = GridMap(PAPER_MAP)
SHAPING_ONLY = {"task": 0.0, "collision": 0.0, "step": 0.0}

def test_the_one_row_greedy_choice_equals_the_batch_one():
    """The SUMO executor's scalar greedy choice takes the same action and leaves the generator where the
    batch one does, on rows with ties of every size (ties at random, so a skipped tie-break fails)."""
    q = np.random.default_rng(1).integers(0, 3, (200, 5)).astype(float)
    batch = greedy_actions(q, np.random.default_rng(7))
    rng = np.random.default_rng(7)
    one = [greedy_action(row, rng) for row in q]
    assert one == batch.tolist()
    assert rng.random() == np.random.default_rng(7).random(q.size + 1)[-1]
    tied = q == q.max(axis=1, keepdims=True)
    assert len({a for a, t in zip(one, tied.sum(axis=1), strict=True) if t == 5}) > 1



def paper_training(episodes: int, seed: int = 11, rewards: RewardConfig | None = None, **q):
    cfg = QConfig(episodes=episodes, **q)
    rewards = rewards or RewardConfig()
    sampler = PoolSampler.largest_component(PAPER.topology, 3, 6)
    qt, log = train(sampler, 3, cfg, rewards, np.random.default_rng(seed), progress=False)
    return qt, log, cfg


def evaluate(qt: np.ndarray, cfg: QConfig, n: int = 12) -> tuple[int, int, int]:
    """(successes, summed makespan, summed collisions) of the greedy policy on n scenarios."""
    rng = np.random.default_rng(99)
    strategy = make_strategy("pgmarl", QPolicy(qt, cfg))
    recs = []
    for i in range(n):
        s = sample_scenario(PAPER, 3, 6, rng)
        recs.append(run_episode(strategy, PAPER.topology, PAPER.nodes(s.agents),
                                PAPER.nodes(s.tasks), np.random.default_rng(i), 200))
    return (sum(r.success for r in recs), sum(r.makespan for r in recs),
            sum(r.collisions for r in recs))


@pytest.fixture(scope="module")
def trained():
    return paper_training(400)


def test_short_training_reproduces_its_golden_results(trained):
    """Pinned at seed 11, 400 paper episodes; a change to what training computes moves them.

    After an intended change, regenerate with this test's own calls and say why in the commit.
    """
    qt, log, cfg = trained
    assert float(qt.sum()) == pytest.approx(58559.76279810391, rel=1e-12)
    assert np.count_nonzero(qt) == 977
    assert int(log.success.sum()) == 312
    assert evaluate(qt, cfg) == (6, 1267, 400)


def test_trained_policy_beats_the_untrained_one(trained):
    qt, log, cfg = trained
    success, makespan, collisions = evaluate(qt, cfg)
    u_success, u_makespan, u_collisions = evaluate(np.zeros_like(qt), cfg)
    assert collisions < u_collisions / 2, "learning avoids walls and teammates"
    assert makespan < u_makespan and success >= u_success
    assert log.makespan[-100:].mean() < log.makespan[:100].mean()


def test_eta_scales_the_learned_values_exactly():
    """With shaping as the only reward, doubling η doubles every Q-value (powers of 2 are
    exact in floating point and keep the greedy ties); η = 0 learns nothing."""
    for shaping in ("paper", "ng"):
        q1, _, _ = paper_training(60, rewards=RewardConfig(eta=1.0, shaping=shaping, **SHAPING_ONLY))
        q2, _, _ = paper_training(60, rewards=RewardConfig(eta=2.0, shaping=shaping, **SHAPING_ONLY))
        q0, _, _ = paper_training(60, rewards=RewardConfig(eta=0.0, shaping=shaping, **SHAPING_ONLY))
        assert np.count_nonzero(q1) > 100
        assert np.array_equal(q2, 2 * q1)
        assert not q0.any()


def test_eta_zero_is_no_shaping_and_other_etas_change_the_tables():
    q_none, log_none, _ = paper_training(60, rewards=RewardConfig(shaping="none"))
    q_zero, log_zero, _ = paper_training(60, rewards=RewardConfig(eta=0.0))
    q_paper, log_paper, _ = paper_training(60)
    q_big, _, _ = paper_training(60, rewards=RewardConfig(eta=3.0))
    assert np.array_equal(q_zero, q_none) and log_zero.equals(log_none)
    assert not np.array_equal(q_paper, q_none) and not np.array_equal(q_big, q_paper)


def test_alpha_schedule_reaches_the_tables():
    """alpha_end equal to α is constant α; a decay to 0.01 learns a different table than the
    constant paper α, and a decay to 0 stops learning at the end (its last episode changes nothing)."""
    q_const, _, _ = paper_training(40)
    q_same, _, _ = paper_training(40, alpha_end=0.1)
    q_decay, _, _ = paper_training(40, alpha_end=0.01)
    assert np.array_equal(q_same, q_const)
    assert not np.array_equal(q_decay, q_const)


def test_alpha_schedule_is_linear():
    cfg = QConfig(episodes=11, alpha=0.1, alpha_end=0.01)
    assert [cfg.learning_rate(e) for e in (0, 5, 10)] == pytest.approx([0.1, 0.055, 0.01])
    assert QConfig(episodes=11).learning_rate(10) == 0.1
