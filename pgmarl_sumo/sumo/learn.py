"""Tabular Q-learning on :class:`~pgmarl_sumo.sumo.env.SumoFleetEnv` rollouts: one rollout, and learning
from it (``train --in-sumo``; the rounds of rollouts are :mod:`pgmarl_sumo.runs.sumo_training`'s).

The learner is the core one (:func:`pgmarl_sumo.core.qtable.q_update`, the same
:class:`~pgmarl_sumo.core.qtable.QConfig` schedules and table layout): one
transition per agent decision, from the PG-MARL state index at one junction
to the next, its reward every term paid in between, γ applied per decision.
A service ending cuts the bootstrap (the agent's sub-task is over), as does
the episode ending before the horizon or the vehicle leaving the simulation;
a decision still open at the horizon is not learned from. Actions are
ε-greedy over all five, as on the grid: a move that cannot be driven means
the broadcast hop, in training as when the table drives ``run``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pgmarl_sumo.core.qtable import greedy_action, q_update
from pgmarl_sumo.core.topology import N_ACTIONS

#: episodes per round (they act on the same table); fixed, so results do not depend on the workers
BATCH = 4
#: the columns of a rollout's transitions as a job result holds them
TRANSITION_COLUMNS = ("agent", "state", "action", "reward", "next_state", "terminal")
LOG_COLUMNS = ("episode", "epsilon", "decisions", "tasks_done", "conflicts", "makespan_s", "return",
               "success", "error")


@dataclass(frozen=True)
class Transitions:
    """One rollout's transitions in time order (one per agent decision) and its episode record."""

    agents: np.ndarray
    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_states: np.ndarray
    terminal: np.ndarray
    record: dict

    def result(self) -> dict:
        """As a job result: the transitions as one frame, the record as scalars."""
        arrays = (self.agents, self.states, self.actions, self.rewards, self.next_states, self.terminal)
        frame = pd.DataFrame(dict(zip(TRANSITION_COLUMNS, arrays, strict=True)))
        return {"transitions": frame, **self.record}

    @classmethod
    def from_result(cls, result: dict) -> Transitions:
        """The transitions a job result holds (the inverse of :meth:`result`)."""
        frame = result["transitions"]
        return cls(*(frame[c].to_numpy() for c in TRANSITION_COLUMNS),
                   record={k: v for k, v in result.items() if k != "transitions"})


def rollout(env, q: np.ndarray, tables: np.ndarray, eps: float, seed: int) -> Transitions:
    """One ε-greedy episode of ``env`` on tables ``q`` (agent i uses ``q[tables[i]]``)."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    rows: list[tuple] = []
    open_: dict[str, list] = {}  # agent -> [state, action, reward so far]
    while True:
        actions = {}
        for agent in env.agents:
            if not infos[agent]["acting"]:
                continue
            v, s = env.possible_agents.index(agent), int(obs[agent][0])
            if agent in open_:
                rows.append((v, *open_.pop(agent), s, False))
            a = int(rng.integers(N_ACTIONS)) if rng.random() < eps else \
                greedy_action(q[tables[v], s], rng)
            actions[agent] = a
            open_[agent] = [s, a, 0.0]
        if not env.agents:
            break
        obs, rewards, terms, truncs, infos = env.step(actions)
        for agent, r in rewards.items():
            if agent not in open_:
                continue
            open_[agent][2] += r
            if infos[agent]["subtask_done"] or terms[agent]:
                s, a, ret = open_.pop(agent)
                rows.append((env.possible_agents.index(agent), s, a, ret, s, True))
            elif truncs[agent]:
                del open_[agent]
    cols = list(zip(*rows, strict=True)) if rows else [()] * 6
    arr = [np.array(c, dtype=dt) for c, dt in zip(cols, (np.int64, np.int64, np.int64, float, np.int64, bool),
                                                   strict=True)]
    keep = ("tasks_done", "conflicts", "makespan_s", "success", "decisions")
    return Transitions(*arr, record={k: env.result[k] for k in keep})


def learn(q: np.ndarray, tables: np.ndarray, tr: Transitions, alpha: float, gamma: float) -> None:
    """Apply a rollout's transitions to ``q`` in time order (in place)."""
    for i in range(tr.agents.size):
        sl = slice(i, i + 1)
        q_update(q, tables[tr.agents[sl]], tr.states[sl], tr.actions[sl], tr.rewards[sl], tr.next_states[sl],
                 tr.terminal[sl], alpha, gamma)


def episode_seeds(seed: int, n: int, stream: int = 2) -> list[int]:
    """The env seeds of ``n`` episodes drawn from ``stream`` of ``seed``: stream 2 is what training in
    SUMO rolls out, so another stream gives episodes training never sees."""
    return [int(np.random.default_rng(c).integers(0, 2**31 - 1))
            for c in np.random.SeedSequence([seed, stream]).spawn(n)]
