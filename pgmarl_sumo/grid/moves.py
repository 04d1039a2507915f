"""Synchronous two-phase moves: collect intents, resolve conflicts, commit.

The project's collision model: a move into a barrier, a closed edge or the
boundary is a *static* collision (the agent stays); then moves into one node or
swapping two agents are blocked, repeatedly until none remains (cascades, like
POGEMA's ``block_both``), one *agent* collision per blocked agent. Invariants,
each tested: no shared node, no swap, no dependence on agent order, an agent ends
at its intended node or its start. Following and rotations are allowed.
``docs/grid.md`` states the model in full.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Resolution(NamedTuple):
    """Outcome of one synchronous step."""

    new_pos: np.ndarray  #: node of each agent after the step
    moved: np.ndarray  #: the agent changed node
    static_blocked: np.ndarray  #: blocked by a barrier, closure or the boundary
    agent_blocked: np.ndarray  #: blocked by a vertex or swap conflict


def resolve(pos: np.ndarray, intended: np.ndarray, n_nodes: int) -> Resolution:
    """Resolve one synchronous step.

    Args:
        pos: ``(k,)`` current node per agent (distinct).
        intended: ``(k,)`` node each agent tries to reach; its own node for a
            stay, -1 for a move blocked by the static world.
        n_nodes: number of nodes (sizes the occupancy tables).
    """
    static = intended < 0
    nxt = np.where(static, pos, intended)
    moving = nxt != pos
    agent_blocked = np.zeros(pos.size, dtype=bool)
    occupant = np.full(n_nodes, -1, dtype=np.int64)
    occupant[pos] = np.arange(pos.size)
    while np.count_nonzero(moving):
        counts = np.bincount(nxt, minlength=n_nodes)
        vertex = moving & (counts[nxt] > 1)
        j = occupant[nxt]
        swap = moving & (j >= 0) & (nxt[np.maximum(j, 0)] == pos)
        block = vertex | swap
        if not np.count_nonzero(block):
            break
        nxt = np.where(block, pos, nxt)
        moving &= ~block
        agent_blocked |= block
    return Resolution(nxt, moving, static, agent_blocked)
