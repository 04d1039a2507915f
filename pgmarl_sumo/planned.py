"""``hungarian-pp``: Hungarian targets, prioritized space-time planning, executed open loop.

The plan (:func:`allocation.prioritized.plan_prioritized`) is computed over
the current Hungarian targets and followed step by step; it is recomputed
when any target changes (a task was completed), when the plan runs out, and,
while some agent found no path, at every step (wait and replan). Priority:
the agent farthest from its target plans first (ties by index); agents
without a target wait and are obstacles for the others. The plan horizon is
``horizon_factor × (largest target distance + number of agents)``, at least
``min_horizon`` steps. Being a centralised planner, this is a reference, not
a decentralised policy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from allocation.prioritized import plan_prioritized
from pgmarl_sumo.fleet import FleetEnv
from pgmarl_sumo.strategy import Strategy
from pgmarl_sumo.topology import STAY


@dataclass
class HungarianPP(Strategy):
    """Hungarian assignment + prioritized planning with a reservation table."""

    horizon_factor: float = 2.0
    """Horizon as a multiple of (largest target distance + agents)."""
    min_horizon: int = 16
    """Smallest horizon planned."""
    name = "hungarian-pp"

    def __post_init__(self) -> None:
        self._env: FleetEnv | None = None

    def _replan(self, env: FleetEnv) -> None:
        targets = env.target_nodes()
        dist = env.target_fields()[np.arange(env.pos.size), env.pos]
        finite = np.where(np.isfinite(dist), dist, -1.0)
        horizon = max(self.min_horizon,
                      int(self.horizon_factor * (finite.max() + env.pos.size)))
        order = np.lexsort((np.arange(env.pos.size), -finite))
        plan = plan_prioritized(env.topology.move_table(), env.pos, targets, horizon, order)
        self._env, self._t0, self._paths, self._stuck = env, env.t, plan.paths, plan.stuck
        self._targets = targets

    def _stale(self, env: FleetEnv) -> bool:
        if env is not self._env or self._stuck.any():
            return True
        step = env.t - self._t0
        return (step + 1 >= self._paths.shape[1]
                or bool((env.target_nodes() != self._targets).any())
                or bool((self._paths[:, step] != env.pos).any()))

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        if self._stale(env):
            self._replan(env)
        nxt = self._paths[:, env.t - self._t0 + 1]
        moves = env.topology.move_table()[env.pos]
        hit = moves == nxt[:, None]
        return np.where(hit.any(axis=1), np.argmax(hit, axis=1), STAY)
