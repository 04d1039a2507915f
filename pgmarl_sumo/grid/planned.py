"""Centralised planners over the dispatch's targets, executed open loop: references, not policies.

They take the targets of ``hungarian-bfs`` (or of a sequence plan) and plan every agent's path jointly
in space-time; the plan is followed step by step and recomputed when a target
changes, when it runs out and when an agent is not where it says.
``hungarian-pp`` (:class:`HungarianPP`) is prioritized planning, the agent farthest
from its target first; ``hungarian-cbs`` (:class:`HungarianCBS`) conflict-based
search per leg, optimal then bounded (w = 1.5) within a node budget, then a
partial leg, then prioritized planning; ``vrp-cbs`` (:class:`VrpCBS`) the same legs
to the targets of a sequence plan of every task (the ``vrp`` allocator).
:meth:`HungarianCBS.stats` counts how each leg was solved. ``docs/grid.md`` states
the horizon, costs and tie rules.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pgmarl_sumo.allocation.cbs import conflict_based_search
from pgmarl_sumo.allocation.prioritized import Plan, plan_prioritized
from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.strategy import Strategy


@dataclass
class _PlannedStrategy(Strategy):
    """Follow a joint space-time plan over the current targets; replan when it is stale."""

    horizon_factor: float = 2.0
    """Horizon as a multiple of (largest target distance + agents)."""
    min_horizon: int = 16
    """Smallest horizon planned."""

    def __post_init__(self) -> None:
        self._env: FleetEnv | None = None

    def _plan(self, env: FleetEnv, targets: np.ndarray, horizon: int, order: np.ndarray) -> Plan:
        raise NotImplementedError

    def _start(self, env: FleetEnv | None) -> None:
        """A new episode begins (reset per-episode counters)."""

    def _replan(self, env: FleetEnv) -> None:
        targets = env.target_nodes()
        dist = env.target_fields()[np.arange(env.pos.size), env.pos]
        finite = np.where(np.isfinite(dist), dist, -1.0)
        horizon = max(self.min_horizon,
                      int(self.horizon_factor * (finite.max() + env.pos.size)))
        order = np.lexsort((np.arange(env.pos.size), -finite))
        plan = self._plan(env, targets, horizon, order)
        self._env, self._t0, self._paths, self._stuck = env, env.t, plan.paths, plan.stuck
        self._targets = targets

    def _stale(self, env: FleetEnv) -> bool:
        if env is not self._env:
            self._start(env)
            return True
        if self._stuck.any():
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


@dataclass
class HungarianPP(_PlannedStrategy):
    """Hungarian assignment + prioritized planning with a reservation table."""

    name = "hungarian-pp"

    def _plan(self, env: FleetEnv, targets: np.ndarray, horizon: int, order: np.ndarray) -> Plan:
        return plan_prioritized(env.topology.move_table(), env.pos, targets, horizon, order)


@dataclass
class HungarianCBS(_PlannedStrategy):
    """Hungarian assignment + conflict-based search per leg (prioritized planning as fallback)."""

    weights: tuple[float, ...] = (1.0, 1.5)
    """Suboptimality bounds tried in turn (1: optimal CBS); each leg costs ≤ w × its optimum."""
    max_nodes: int = 100
    """Constraint-tree nodes each search may expand."""
    max_seconds: float | None = None
    """Wall-time budget of each search (None: none; a time budget makes runs machine-dependent)."""
    leave_at_goal: bool = True
    """While open tasks wait for an agent, plan one that reaches its target as gone (it is handed a
    task at once and the leg is replanned); False: as staying there, free to step aside."""
    near_tasks: bool = True
    """Among equally cheap plans prefer paths through open tasks (a visit completes one, whoever
    makes it) and near the tasks still to hand out (:meth:`tie_cost`); False: the first moves in
    action order."""
    name = "hungarian-cbs"

    def __post_init__(self) -> None:
        super().__post_init__()
        self._start(None)

    def _start(self, env: FleetEnv | None) -> None:
        self.legs = self.bounded = self.partial = self.fallbacks = 0
        self.plan_s = 0.0
        self._fallback_targets: np.ndarray | None = None

    def stats(self) -> dict[str, float]:
        """This episode's planning counters (columns of the evaluation records)."""
        return {"legs": self.legs, "bounded_legs": self.bounded, "partial_legs": self.partial,
                "fallback_legs": self.fallbacks, "plan_s": self.plan_s}

    @staticmethod
    def tie_cost(env: FleetEnv) -> np.ndarray:
        """``(nodes,)`` hops to the nearest open task no agent holds (any open task if all are held),
        0 on every open task: the search's tie-break between equally cheap plans."""
        free = env.remaining.copy()
        free[env.targets[env.targets >= 0]] = False
        near = env.potentials.field[free if free.any() else env.remaining].min(axis=0)
        near[env.tasks[env.remaining]] = 0
        return np.where(np.isfinite(near), near, env.topology.n_nodes).astype(np.int64)

    def _search(self, moves: np.ndarray, env: FleetEnv, goals: np.ndarray, horizon: int,
                weights: tuple[float, ...]) -> np.ndarray | None:
        """Paths of the first search of ``weights`` that succeeds, or None."""
        waiting = np.count_nonzero(env.remaining) > np.count_nonzero(env.targets >= 0)
        tie_cost = self.tie_cost(env) if self.near_tasks else None
        for w in weights:
            res = conflict_based_search(moves, env.pos, goals, horizon, weight=w,
                                        max_nodes=self.max_nodes, max_seconds=self.max_seconds,
                                        dist=env.target_fields(), tie_cost=tie_cost,
                                        leave_at_goal=self.leave_at_goal and waiting)
            if res.paths is not None:
                self.bounded += int(w > 1)
                return res.paths
            if res.status == "infeasible":
                return None
        return None

    def _plan(self, env: FleetEnv, targets: np.ndarray, horizon: int, order: np.ndarray) -> Plan:
        start = time.perf_counter()
        try:
            moves = env.topology.move_table()
            if self._fallback_targets is not None and (self._fallback_targets == targets).all():
                # an agent of the fallback plan is still waiting: replan that leg the cheap way
                return plan_prioritized(moves, env.pos, targets, horizon, order)
            self.legs += 1
            self._fallback_targets = None
            none = np.zeros(env.pos.size, dtype=bool)
            paths = self._search(moves, env, targets, horizon, self.weights)
            if paths is not None:
                return Plan(paths, none)
            # only the agent nearest to its target heads for it; the others make room
            self.partial += 1
            nearest = order[::-1][targets[order[::-1]] >= 0][0]
            alone = np.where(np.arange(env.pos.size) == nearest, targets, -1)
            paths = self._search(moves, env, alone, horizon, self.weights[:1])
            if paths is not None:
                return Plan(paths, none)
            self.fallbacks += 1
            plan = plan_prioritized(moves, env.pos, targets, horizon, order)
            if plan.stuck.any():
                self._fallback_targets = targets
            return plan
        finally:
            self.plan_s += time.perf_counter() - start


@dataclass
class VrpCBS(HungarianCBS):
    """A minimum-makespan sequence plan of every task (each agent's first task its target), each leg by
    conflict-based search as ``hungarian-cbs``'s."""

    name = "vrp-cbs"
    allocator = "vrp"
