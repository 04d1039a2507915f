"""Independent tabular Q-learning, as the paper (Section 2.3): the tables, their settings, the update.

One ``(144, 5)`` table per agent (or one shared) over the observation of
:mod:`pgmarl_sumo.core.observation`; ε decays linearly from 0.9 to 0.05 over the
training episodes; α = 0.1 (constant, or decayed linearly to ``alpha_end``),
γ = 0.95. The update is ``Q(s,a) ← Q(s,a) + α·(r + γ·max Q(s′,·) − Q(s,a))``; the
caller cuts the bootstrap on termination, never on truncation. Both worlds learn
with these pieces: the grid's training loop (:mod:`pgmarl_sumo.grid.training`)
and training in SUMO (:mod:`pgmarl_sumo.sumo.learn`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from pgmarl_sumo.core.observation import N_STATES, Sensing, StateKind
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import N_ACTIONS
from pgmarl_sumo.core.validation import COUNT, UNIT, Range, check_fields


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


@dataclass(eq=False)
class QTable:
    """Learned Q-values, ``(tables, 144, 5)``, and the settings that shaped their states.

    Agent i uses table ``i mod tables``. The grid's ``pgmarl`` strategy
    (:class:`pgmarl_sumo.grid.strategies.QPolicy`) is a QTable that acts; the SUMO
    controllers read one directly. It never learns by itself: see :func:`q_update`.
    """

    q: np.ndarray
    cfg: QConfig = field(default_factory=QConfig)

    @classmethod
    def zeros(cls, n_agents: int, cfg: QConfig) -> QTable:
        """Zero tables for ``n_agents`` (one table when ``cfg.shared_table``)."""
        return cls(np.zeros((1 if cfg.shared_table else n_agents, N_STATES, N_ACTIONS)), cfg)

    def agent_tables(self, n_agents: int) -> np.ndarray:
        """The table index of each of ``n_agents`` agents."""
        return np.arange(n_agents) % len(self.q)

    def rows(self, agents: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``(k, 5)`` Q-values of each agent's table at its state."""
        return self.q[np.asarray(agents) % len(self.q), states]


def greedy_actions(q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Row-wise argmax of ``q`` with ties broken uniformly at random."""
    best = q == q.max(axis=1, keepdims=True)
    return np.argmax(best * rng.random(q.shape), axis=1)


def greedy_action(q_row: np.ndarray, rng: np.random.Generator) -> int:
    """:func:`greedy_actions` of one row, on Python floats: the same draws, the same choice."""
    row, draw = q_row.tolist(), rng.random(len(q_row)).tolist()
    best = max(row)
    return max(range(len(row)), key=lambda i: draw[i] if row[i] == best else 0.0)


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


def config_dict(cfg: QConfig, rewards: RewardConfig) -> dict:
    """Both configs as one JSON-ready dict (the policy file's metadata)."""
    return {"q": asdict(cfg), "rewards": asdict(rewards)}
