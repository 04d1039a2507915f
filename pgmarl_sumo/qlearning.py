"""Independent tabular Q-learning, exactly as the paper (Section 2.3).

Each agent keeps its own ``(144, 5)`` Q-table over the observation of
:mod:`pgmarl_sumo.observation` (or, with ``shared_table``, all agents learn
one); ε decays linearly from 0.9 to 0.05 over the training episodes; α = 0.1
(constant, or decayed linearly to ``alpha_end``), γ = 0.95. The update is
``Q(s,a) ← Q(s,a) + α·(r + γ·max Q(s′,·) − Q(s,a))``. Reaching one's own
target ends that agent's sub-task: the bootstrap is cut there (and when every
task is done), never on truncation at the step cap. Agents without a target
neither act nor learn.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pgmarl_sumo.fleet import FleetEnv
from pgmarl_sumo.observation import N_STATES, Sensing, StateKind, encode
from pgmarl_sumo.rewards import RewardConfig, reward_terms, total_reward
from pgmarl_sumo.topology import N_ACTIONS, STAY, Topology
from pgmarl_sumo.validation import COUNT, UNIT, Range, check_fields

#: ``sampler(rng) -> (topology, agent_nodes, task_nodes)``: one training scenario.
Sampler = Callable[[np.random.Generator], tuple[Topology, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class QConfig:
    """Q-learning settings; defaults are the paper's values."""

    episodes: int = 2500
    """Training episodes."""
    alpha: float = 0.1
    """Learning rate α (at the first episode)."""
    alpha_end: float | None = None
    """α at the last episode, decayed linearly like ε; ``None`` keeps α constant (paper)."""
    gamma: float = 0.95
    """Discount γ."""
    eps_start: float = 0.9
    """ε at the first episode."""
    eps_end: float = 0.05
    """ε at the last episode (linear decay)."""
    max_steps: int = 200
    """Step cap of a training episode."""
    state_kind: StateKind = "target-sign"
    """Direction signal: the paper's ``target-sign`` or ``next-hop-sign``."""
    sensing: Sensing = "static"
    """O_local: the paper's ``static`` or ``static+teammates``."""
    shared_table: bool = False
    """One Q-table updated by every agent (parameter sharing; the agents are identical)
    instead of the paper's one table per agent."""

    def __post_init__(self) -> None:
        check_fields(self, episodes=COUNT, alpha=Range(0.0, 1.0, open_lo=True), alpha_end=UNIT,
                     gamma=UNIT, eps_start=UNIT, eps_end=UNIT, max_steps=COUNT)

    def epsilon(self, episode: int) -> float:
        """Linear ε schedule over ``episodes``."""
        frac = episode / max(1, self.episodes - 1)
        return self.eps_start + (self.eps_end - self.eps_start) * frac

    def learning_rate(self, episode: int) -> float:
        """α of ``episode``: constant, or linear from ``alpha`` to ``alpha_end``."""
        if self.alpha_end is None:
            return self.alpha
        frac = episode / max(1, self.episodes - 1)
        return self.alpha + (self.alpha_end - self.alpha) * frac


def greedy_actions(q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Row-wise argmax of ``q`` with ties broken uniformly at random."""
    best = q == q.max(axis=1, keepdims=True)
    return np.argmax(best * rng.random(q.shape), axis=1)


def q_update(
    q: np.ndarray,
    agents: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_states: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
) -> None:
    """One tabular Q-learning update per listed agent (in place on ``q[agent]``).

    ``agents`` are table indices; when several agents share a table and hit the
    same entry, each adds its own increment computed from the old value.
    """
    boot = np.where(terminal, 0.0, q[agents, next_states].max(axis=1))
    old = q[agents, states, actions]
    np.add.at(q, (agents, states, actions), alpha * (rewards + gamma * boot - old))


def observe(env: FleetEnv, cfg: QConfig) -> np.ndarray:
    """State index of every agent in ``env`` under ``cfg``'s observation."""
    return encode(
        env.topology, env.pos, env.target_nodes(), env.target_fields(), cfg.state_kind, cfg.sensing
    )


def train(
    sampler: Sampler,
    n_agents: int,
    cfg: QConfig,
    rewards: RewardConfig,
    rng: np.random.Generator,
    *,
    progress: bool = True,
) -> tuple[np.ndarray, pd.DataFrame]:
    """Train one Q-table per agent; returns ``(q, train_log)``.

    ``q`` has shape ``(n_agents, 144, 5)`` (``(1, 144, 5)`` with a shared table);
    ``train_log`` one row per episode: episode, epsilon, total_steps, collisions,
    makespan, return, success.
    """
    tables = np.zeros(n_agents, dtype=np.int64) if cfg.shared_table else np.arange(n_agents)
    q = np.zeros((1 if cfg.shared_table else n_agents, N_STATES, N_ACTIONS))
    log = np.zeros((cfg.episodes, 6))
    for ep in tqdm(range(cfg.episodes), desc="training", disable=not progress, leave=False):
        eps = cfg.epsilon(ep)
        alpha = cfg.learning_rate(ep)
        topology, agents, tasks = sampler(rng)
        env = FleetEnv(topology, max_steps=cfg.max_steps)
        env.reset(agents, tasks)
        states = observe(env, cfg)
        ret = 0.0
        while not env.finished and not env.truncated:
            active = env.targets >= 0
            acts = greedy_actions(q[tables, states], rng)
            explore = rng.random(n_agents) < eps
            acts = np.where(explore, rng.integers(0, N_ACTIONS, n_agents), acts)
            acts = np.where(active, acts, STAY)
            out = env.step(acts)
            r = total_reward(reward_terms(rewards, out))
            next_states = observe(env, cfg)
            learners = np.flatnonzero(active)
            terminal = out.reached_target[learners] | env.finished
            q_update(q, tables[learners], states[learners], acts[learners], r[learners],
                     next_states[learners], terminal, alpha, cfg.gamma)
            states = next_states
            ret += float(r.sum())
        makespan = env.makespan if env.finished else env.t
        log[ep] = (eps, env.total_steps, env.static_collisions + env.agent_collisions,
                   makespan, ret, env.finished)
    train_log = pd.DataFrame(log, columns=["epsilon", "total_steps", "collisions", "makespan",
                                           "return", "success"])
    train_log.insert(0, "episode", np.arange(cfg.episodes))
    train_log = train_log.astype({"total_steps": int, "collisions": int, "makespan": int,
                                  "success": bool})
    return q, train_log


def config_dict(cfg: QConfig, rewards: RewardConfig) -> dict:
    """Both configs as one JSON-ready dict (the policy file's metadata)."""
    return {"q": asdict(cfg), "rewards": asdict(rewards)}
