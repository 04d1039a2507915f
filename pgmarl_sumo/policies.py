"""Strategies behind one interface: observations in, actions out.

A strategy names the allocation it needs (``allocator``, ``metric``,
``reassign``, used to build its :class:`~pgmarl_sumo.fleet.FleetEnv`) and maps
the environment to one action per agent in :meth:`act`. Agents without a
target stay. Build one by name with :func:`make_strategy`.

- ``greedy``: each agent independently heads for its Manhattan-nearest task
  (re-chosen every step) and takes the move that reduces that distance: the
  larger axis first, the other reducing axis if its proximity sensor reports
  the first blocked. It knows nothing of walls beyond the adjacent cell.
- ``hungarian-bfs``: Hungarian assignment over BFS distances, recomputed on
  task completion; each agent follows a BFS shortest path (a uniformly random
  one among equals, drawn step by step), blind to teammates.
- ``pgmarl``: the learned Q-tables, greedy in their own observation (ties at
  random), Hungarian targets as for ``hungarian-bfs``.
- ``hungarian-pp``: Hungarian targets, prioritized space-time planning
  (:mod:`pgmarl_sumo.planned`).
- ``hungarian-cbs``: Hungarian targets, each leg planned jointly by
  conflict-based search (:mod:`pgmarl_sumo.planned`).
- ``<name>+shield``: any of the above behind the PIBT safety shield
  (:mod:`pgmarl_sumo.shield`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from pgmarl_sumo.fleet import FleetEnv
from pgmarl_sumo.observation import descent_moves
from pgmarl_sumo.qlearning import QConfig, greedy_actions, observe
from pgmarl_sumo.topology import DOWN, LEFT, RIGHT, STAY, UP


class Strategy:
    """Base: allocation settings plus :meth:`act`."""

    name: ClassVar[str]
    allocator: ClassVar[str] = "hungarian"
    metric: ClassVar[str] = "bfs"
    reassign: ClassVar[str] = "on-completion"

    def make_env(self, topology, max_steps: int) -> FleetEnv:
        """A FleetEnv with this strategy's allocation."""
        return FleetEnv(topology, allocator=self.allocator, metric=self.metric,
                        reassign=self.reassign, max_steps=max_steps)

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError


class Greedy(Strategy):
    name = "greedy"
    allocator = "greedy"
    metric = "manhattan"
    reassign = "every-step"

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        topo = env.topology
        targets = env.target_nodes()
        delta = topo.xy[np.where(targets >= 0, targets, env.pos)] - topo.xy[env.pos]
        dx, dy = delta[:, 0], delta[:, 1]
        vertical = np.where(dy > 0, UP, DOWN)
        horizontal = np.where(dx > 0, RIGHT, LEFT)
        prefer_v = np.abs(dy) >= np.abs(dx)
        first = np.where(prefer_v, vertical, horizontal)
        second = np.where(prefer_v, horizontal, vertical)
        second_useful = np.where(prefer_v, dx != 0, dy != 0)
        moves = topo.move_table()[env.pos]
        rows = np.arange(env.pos.size)
        use_second = (moves[rows, first] < 0) & second_useful & (moves[rows, second] >= 0)
        acts = np.where(use_second, second, first)
        return np.where((targets >= 0) & ((dx != 0) | (dy != 0)), acts, STAY)


class HungarianBFS(Strategy):
    name = "hungarian-bfs"

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        return descent_moves(env.topology, env.pos, env.target_fields(), rng)


@dataclass
class QPolicy(Strategy):
    """Execution of learned Q-tables; agent i uses table ``i mod len(q)``."""

    q: np.ndarray
    cfg: QConfig = field(default_factory=QConfig)
    name: ClassVar[str] = "pgmarl"

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        states = observe(env, self.cfg)
        tables = np.arange(env.pos.size) % len(self.q)
        acts = greedy_actions(self.q[tables, states], rng)
        return np.where(env.targets >= 0, acts, STAY)


def _hungarian_pp() -> Strategy:
    from pgmarl_sumo.planned import HungarianPP  # planned imports this module

    return HungarianPP()


def _hungarian_cbs() -> Strategy:
    from pgmarl_sumo.planned import HungarianCBS  # planned imports this module

    return HungarianCBS()


BASELINES: dict[str, Callable[[], Strategy]] = {
    "greedy": Greedy, "hungarian-bfs": HungarianBFS, "hungarian-pp": _hungarian_pp,
    "hungarian-cbs": _hungarian_cbs,
}
#: the paper's three strategies (the ``paper`` command's default)
STRATEGY_NAMES: tuple[str, ...] = ("greedy", "hungarian-bfs", "pgmarl")
SHIELD_SUFFIX = "+shield"
#: every name :func:`make_strategy` knows
ALL_STRATEGIES: tuple[str, ...] = (
    STRATEGY_NAMES + ("hungarian-pp", "hungarian-cbs")
    + tuple(f"{n}{SHIELD_SUFFIX}" for n in STRATEGY_NAMES + ("hungarian-pp", "hungarian-cbs"))
)


def make_strategy(name: str, policy: QPolicy | None = None) -> Strategy:
    """The strategy called ``name`` (one of :data:`ALL_STRATEGIES`); ``pgmarl`` needs ``policy``."""
    if name.endswith(SHIELD_SUFFIX):
        from pgmarl_sumo.shield import Shielded  # shield imports this module

        return Shielded(make_strategy(name.removesuffix(SHIELD_SUFFIX), policy))
    if name == "pgmarl":
        if policy is None:
            raise ValueError("the pgmarl strategy needs a trained policy")
        return policy
    try:
        return BASELINES[name]()
    except KeyError:
        raise KeyError(f"unknown strategy {name!r}; valid: {', '.join(ALL_STRATEGIES)}") from None
