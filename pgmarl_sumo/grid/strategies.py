"""The grid strategies and their factory :func:`make_strategy` (names: :mod:`pgmarl_sumo.core.registry`).

``greedy`` (Manhattan-nearest task, re-chosen every step), ``hungarian-bfs``
(Hungarian targets over BFS distances, a random shortest path), ``pgmarl`` (the
learned Q-tables, :class:`QPolicy`), the planners ``hungarian-pp`` and
``hungarian-cbs`` (:mod:`pgmarl_sumo.grid.planned`) and ``NAME+shield`` (any of them
behind :mod:`pgmarl_sumo.grid.shield`). Agents without a target stay.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from pgmarl_sumo.core.observation import descent_moves
from pgmarl_sumo.core.qtable import QTable, greedy_actions
from pgmarl_sumo.core.registry import PAPER_STRATEGIES, SHIELD_SUFFIX, grid_strategy_names
from pgmarl_sumo.core.topology import DOWN, LEFT, RIGHT, STAY, UP
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.planned import HungarianCBS, HungarianPP, VrpCBS
from pgmarl_sumo.grid.shield import Shielded
from pgmarl_sumo.grid.strategy import Strategy
from pgmarl_sumo.grid.training import observe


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

    def kernel_args(self) -> dict | None:
        return {"kind": "greedy"}


class HungarianBFS(Strategy):
    name = "hungarian-bfs"

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        return descent_moves(env.topology, env.pos, env.target_fields(), rng)

    def kernel_args(self) -> dict | None:
        return {"kind": "hungarian-bfs"}


@dataclass(eq=False)
class QPolicy(QTable, Strategy):
    """The ``pgmarl`` strategy: a :class:`~pgmarl_sumo.core.qtable.QTable` that acts greedily on the grid."""

    name: ClassVar[str] = "pgmarl"

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        acts = greedy_actions(self.rows(np.arange(env.pos.size), observe(env, self.cfg)), rng)
        return np.where(env.targets >= 0, acts, STAY)

    def kernel_args(self) -> dict | None:
        return {"kind": "q-table", "q": self.q, "state_kind": self.cfg.state_kind,
                "sensing": self.cfg.sensing}


BASELINES: dict[str, Callable[[], Strategy]] = {
    "greedy": Greedy, "hungarian-bfs": HungarianBFS, "hungarian-pp": HungarianPP,
    "hungarian-cbs": HungarianCBS, "vrp-cbs": VrpCBS,
}
#: the paper's three strategies (the ``paper`` command's default)
STRATEGY_NAMES: tuple[str, ...] = PAPER_STRATEGIES
#: every name :func:`make_strategy` knows
ALL_STRATEGIES: tuple[str, ...] = grid_strategy_names()


def make_strategy(name: str, policy: QPolicy | None = None) -> Strategy:
    """The strategy called ``name`` (one of :data:`ALL_STRATEGIES`); ``pgmarl`` needs ``policy``."""
    if name.endswith(SHIELD_SUFFIX):
        return Shielded(make_strategy(name.removesuffix(SHIELD_SUFFIX), policy))
    if name == "pgmarl":
        if policy is None:
            raise ValueError("the pgmarl strategy needs a trained policy")
        return policy
    try:
        return BASELINES[name]()
    except KeyError:
        raise KeyError(f"unknown strategy {name!r}; valid: {', '.join(ALL_STRATEGIES)}") from None
