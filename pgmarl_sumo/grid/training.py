"""Training PG-MARL on the grid: the episode loop around the core Q-learning of
:mod:`pgmarl_sumo.core.qtable`. Reaching one's own
target ends that agent's sub-task: the bootstrap is cut there (and when every
task is done), never on truncation at the step cap. Agents without a target
neither act nor learn.

:func:`python_episode` is the readable reference of one training episode;
:func:`train` runs the same computation in the compiled kernel
(:mod:`pgmarl_sumo.grid.kernel`), which gives identical tables and logs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.observation import encode
from pgmarl_sumo.core.qtable import QConfig, QTable, greedy_actions, q_update
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import N_ACTIONS, STAY, Topology
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.rewards import reward_terms, total_reward

#: ``sampler(rng) -> (topology, agent_nodes, task_nodes)``: one training scenario.
Sampler = Callable[[np.random.Generator], tuple[Topology, np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class PoolSampler:
    """A :data:`Sampler` drawing agents and tasks on distinct nodes of ``pool``, uniformly.

    One draw is ``rng.choice(pool, n_agents + n_tasks, replace=False)``, agents
    first: what :func:`pgmarl_sumo.grid.maps.sample_scenario` draws on a grid's
    largest component. :func:`train` runs a whole training on such a sampler in
    compiled code.
    """

    topology: Topology
    pool: np.ndarray
    n_agents: int
    n_tasks: int

    def __post_init__(self) -> None:
        if self.pool.size < self.n_agents + self.n_tasks:
            raise InputError(f"{self.pool.size} connected nodes cannot hold {self.n_agents} agents "
                             f"and {self.n_tasks} tasks")

    @classmethod
    def largest_component(cls, topology: Topology, n_agents: int, n_tasks: int) -> PoolSampler:
        """Draws on the largest strongly connected part of ``topology`` (as it is now)."""
        return cls(topology, topology.largest_component(), n_agents, n_tasks)

    def __call__(self, rng: np.random.Generator) -> tuple[Topology, np.ndarray, np.ndarray]:
        pick = rng.choice(self.pool, size=self.n_agents + self.n_tasks, replace=False)
        return self.topology, pick[: self.n_agents], pick[self.n_agents :]


def observe(env: FleetEnv, cfg: QConfig) -> np.ndarray:
    """State index of every agent in ``env`` under ``cfg``'s observation."""
    return encode(
        env.topology, env.pos, env.target_nodes(), env.target_fields(), cfg.state_kind, cfg.sensing
    )


EpisodeResult = tuple[int, int, int, float, bool]
"""``(total_steps, collisions, makespan, return, success)`` of one training episode."""


def python_episode(
    q: np.ndarray,
    tables: np.ndarray,
    topology: Topology,
    agents: np.ndarray,
    tasks: np.ndarray,
    rng: np.random.Generator,
    eps: float,
    alpha: float,
    cfg: QConfig,
    rewards: RewardConfig,
) -> EpisodeResult:
    """One training episode through :class:`FleetEnv`, updating ``q`` in place (the reference)."""
    n_agents = len(agents)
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
    return (env.total_steps, env.static_collisions + env.agent_collisions, makespan, ret,
            env.finished)


def compiled_episode(
    q: np.ndarray,
    tables: np.ndarray,
    topology: Topology,
    agents: np.ndarray,
    tasks: np.ndarray,
    rng: np.random.Generator,
    eps: float,
    alpha: float,
    cfg: QConfig,
    rewards: RewardConfig,
) -> EpisodeResult:
    """:func:`python_episode` through the compiled kernel (:mod:`pgmarl_sumo.grid.kernel`): same results."""
    from pgmarl_sumo.grid import kernel

    return kernel.episode(q, tables, topology, agents, tasks, rng, eps, alpha, cfg.gamma,
                          cfg.max_steps, cfg.state_kind, cfg.sensing, rewards)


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
    makespan, return, success. Episodes run in the compiled kernel
    (:mod:`pgmarl_sumo.grid.kernel`) where it supports the configuration, a whole
    training at once with a :class:`PoolSampler`; else through
    :func:`python_episode`. Both give the same results; :func:`train_python`
    always takes the reference path.
    """
    from pgmarl_sumo.grid import kernel

    if not kernel.supports(cfg.state_kind, cfg.sensing, rewards):
        return _train(sampler, n_agents, cfg, rewards, rng, progress, python_episode)
    if isinstance(sampler, PoolSampler) and sampler.n_agents == n_agents and kernel.pool_supported(
            sampler.topology, sampler.pool, n_agents + sampler.n_tasks):
        return _train_pool(sampler, cfg, rewards, rng, progress)
    return _train(sampler, n_agents, cfg, rewards, rng, progress, compiled_episode)


def train_python(
    sampler: Sampler,
    n_agents: int,
    cfg: QConfig,
    rewards: RewardConfig,
    rng: np.random.Generator,
    *,
    progress: bool = True,
) -> tuple[np.ndarray, pd.DataFrame]:
    """:func:`train` through the pure-Python reference episode only."""
    return _train(sampler, n_agents, cfg, rewards, rng, progress, python_episode)


def _train(sampler: Sampler, n_agents: int, cfg: QConfig, rewards: RewardConfig,
           rng: np.random.Generator, progress: bool,
           run_episode: Callable[..., EpisodeResult]) -> tuple[np.ndarray, pd.DataFrame]:
    table = QTable.zeros(n_agents, cfg)
    q, tables = table.q, table.agent_tables(n_agents)
    log = np.zeros((cfg.episodes, 6))
    for ep in tqdm(range(cfg.episodes), desc="training", disable=not progress, leave=False):
        eps = cfg.epsilon(ep)
        topology, agents, tasks = sampler(rng)
        log[ep, 0] = eps
        log[ep, 1:] = run_episode(q, tables, topology, agents, tasks, rng, eps,
                                  cfg.learning_rate(ep), cfg, rewards)
    return q, _log_frame(log)


def _train_pool(sampler: PoolSampler, cfg: QConfig, rewards: RewardConfig,
                rng: np.random.Generator, progress: bool) -> tuple[np.ndarray, pd.DataFrame]:
    from pgmarl_sumo.grid import kernel

    table = QTable.zeros(sampler.n_agents, cfg)
    q, tables = table.q, table.agent_tables(sampler.n_agents)
    log = np.zeros((cfg.episodes, 6))
    log[:, 0] = [cfg.epsilon(ep) for ep in range(cfg.episodes)]
    alpha = np.array([cfg.learning_rate(ep) for ep in range(cfg.episodes)])
    chunk = 250  # episodes per compiled call, between progress updates
    with tqdm(total=cfg.episodes, desc="training", disable=not progress, leave=False) as bar:
        for lo in range(0, cfg.episodes, chunk):
            hi = min(cfg.episodes, lo + chunk)
            log[lo:hi, 1:] = kernel.train_pool(
                q, tables, sampler.topology, sampler.pool, sampler.n_tasks, rng, log[lo:hi, 0],
                alpha[lo:hi], cfg.gamma, cfg.max_steps, cfg.state_kind, cfg.sensing, rewards)
            bar.update(hi - lo)
    return q, _log_frame(log)


def _log_frame(log: np.ndarray) -> pd.DataFrame:
    train_log = pd.DataFrame(log, columns=["epsilon", "total_steps", "collisions", "makespan",
                                           "return", "success"])
    train_log.insert(0, "episode", np.arange(len(log)))
    return train_log.astype({"total_steps": int, "collisions": int, "makespan": int,
                             "success": bool})
