"""An execution-time safety shield: PIBT-style yielding over any strategy's intents.

:class:`Shielded` wraps a strategy. Each step the base proposes one action per agent
(its *wish*); :func:`shield_step` vetoes wishes into barriers, closures or the
boundary (from the agent's own O_local), then grants moves one agent at a time in
priority order with priority inheritance and backtracking (PIBT, Okumura et al.
2019), so no two agents share a node or swap, whatever the base chose. Priorities
are the steps since an agent's target changed; an agent that had to stay drops to
0, so dead ends resolve. Agents without a target are never pushed. Each exchange
spans at most two hops. Invariants (tested): no shared node, no swap, every move on
an open arc, zero collisions through :func:`pgmarl_sumo.grid.moves.resolve`.
``docs/grid.md`` gives the candidate order and the tie rules.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pgmarl_sumo.core.topology import DIRECTION_VECTORS, N_ACTIONS, STAY
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.strategy import Strategy

#: compass vector of each action (stay is (0, 0)), to tell side-steps from retreats
_VECTORS = np.vstack([DIRECTION_VECTORS, [[0, 0]]])


class ShieldStep(NamedTuple):
    """Outcome of one shielded step (arrays of shape ``(agents,)``)."""

    actions: np.ndarray  #: safe action per agent
    vetoed: np.ndarray  #: the wish went into a barrier, closure or the boundary
    yielded: np.ndarray  #: the final action differs from the (unvetoed) wish
    failed: np.ndarray  #: planned on its own (not pushed), wished to move, had to stay


def shield_step(
    moves: np.ndarray,
    pos: np.ndarray,
    wish: np.ndarray,
    dist: np.ndarray,
    priority: np.ndarray,
    rng: np.random.Generator,
    movable: np.ndarray | None = None,
) -> ShieldStep:
    """Safe joint action from the wished actions (PIBT with the wish first).

    Args:
        moves: ``(n, 5)`` node reached by each action, -1 where blocked.
        pos: ``(k,)`` distinct agent nodes.
        wish: ``(k,)`` wished action per agent (0..4).
        dist: ``(k, n)`` each agent's own potential field (``inf`` rows: no target).
        priority: ``(k,)`` distinct priorities, higher plans first.
        rng: breaks ties among equally good fallback candidates.
        movable: ``(k,)`` agents that may be pushed aside (default all); the
            others only ever stay (agents without a target wait).
    """
    k = pos.size
    n = moves.shape[0]
    wish = np.asarray(wish, dtype=np.int64)
    wish_node = moves[pos, wish]
    vetoed = wish_node < 0
    wish = np.where(vetoed, STAY, wish)
    occupant = np.full(n, -1, dtype=np.int64)
    occupant[pos] = np.arange(k)
    reserved = np.full(n, -1, dtype=np.int64)
    chosen = np.full(k, -1, dtype=np.int64)
    noise = rng.random(moves.shape)  # per (node, action): independent of agent order
    movable = np.ones(k, dtype=bool) if movable is None else np.asarray(movable, dtype=bool)

    def candidates(i: int, parent: int) -> list[int]:
        if not movable[i]:
            return [STAY]
        here = pos[i]
        push = _VECTORS[chosen[parent]] if parent >= 0 else np.zeros(2, dtype=np.int64)
        order = []
        for a in range(N_ACTIONS):
            v = moves[here, a]
            if v < 0 or a == wish[i]:
                continue
            retreat = parent >= 0 and a != STAY and bool((_VECTORS[a] == push).all())
            order.append((dist[i, v], a != STAY, retreat, noise[here, a], a))
        return [int(wish[i])] + [c[-1] for c in sorted(order)]

    def plan(i: int, parent: int) -> bool:
        for a in candidates(i, parent):
            v = moves[pos[i], a]
            if reserved[v] >= 0 or (parent >= 0 and v == pos[parent]):
                continue
            reserved[v] = i
            chosen[i] = a
            j = occupant[v]
            if j >= 0 and j != i and chosen[j] < 0 and not plan(j, i):
                continue
            return True
        reserved[pos[i]] = i
        chosen[i] = STAY
        return False

    top = np.zeros(k, dtype=bool)
    for i in np.argsort(-priority, kind="stable"):
        if chosen[i] < 0:
            top[i] = True
            plan(int(i), -1)
    failed = top & (wish != STAY) & (chosen == STAY)
    return ShieldStep(chosen, vetoed, (chosen != wish) & ~vetoed, failed)


class Shielded(Strategy):
    """``<base>+shield``: the base strategy's intents, made conflict-free by :func:`shield_step`.

    Allocation settings are the base's. Per-episode counters ``vetoes`` and
    ``yields`` reset when a new episode (a new env) starts.
    """

    def __init__(self, base: Strategy) -> None:
        self.base = base
        self.name = f"{base.name}+shield"
        self.allocator = base.allocator
        self.metric = base.metric
        self.reassign = base.reassign
        self.vetoes = 0
        self.yields = 0
        self._env: FleetEnv | None = None

    def make_env(self, topology, max_steps: int) -> FleetEnv:
        return self.base.make_env(topology, max_steps)

    def _start(self, env: FleetEnv, rng: np.random.Generator) -> None:
        self._env = env
        self.vetoes = 0
        self.yields = 0
        self._elapsed = np.zeros(env.pos.size)
        self._tiebreak = rng.permutation(env.pos.size) / (env.pos.size + 1.0)
        self._last_target = env.target_nodes()

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        if env is not self._env:
            self._start(env, rng)
        wish = np.where(env.targets >= 0, self.base.act(env, rng), STAY)
        target = env.target_nodes()
        self._elapsed = np.where(target != self._last_target, 0.0, self._elapsed + 1.0)
        self._last_target = target
        priority = np.where(target >= 0, self._elapsed, -1.0) + self._tiebreak
        out = shield_step(env.topology.move_table(), env.pos, wish, env.target_fields(),
                          priority, rng, movable=target >= 0)
        self._elapsed[out.failed] = 0.0
        self.vetoes += int(out.vetoed.sum())
        self.yields += int(out.yielded.sum())
        return out.actions
