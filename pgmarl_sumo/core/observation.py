"""The PG-MARL observation: direction signs and a 4-bit O_local, as one state index.

``state = ((sx + 1) * 3 + (sy + 1)) * 16 + bits`` with ``sx, sy ∈ {-1, 0, 1}``
and ``bits`` the O_local proximity bits in action order (up, down, left,
right): 9 × 16 = 144 states. Two kinds of direction signal exist:

- ``target-sign`` (the paper): the sign of the displacement to the assigned target;
- ``next-hop-sign``: the sign of the displacement to the next node on a
  shortest path (a descent of the broadcast potential field), which points
  around walls instead of into them.

Sensing is ``static`` (the paper: a bit is 1 where a barrier, closure or the
boundary blocks that direction) or ``static+teammates`` (a fleet vehicle in
the adjacent node sets the bit too). An agent without a target sees signs 0.
"""

from __future__ import annotations

from collections.abc import Container
from typing import Literal

import numpy as np

from pgmarl_sumo.core.topology import DIRECTION_VECTORS, Topology

StateKind = Literal["target-sign", "next-hop-sign"]
Sensing = Literal["static", "static+teammates"]
STATE_KINDS: tuple[str, ...] = ("target-sign", "next-hop-sign")
SENSINGS: tuple[str, ...] = ("static", "static+teammates")
N_STATES = 144


def sign_actions() -> np.ndarray:
    """``(144,)`` the action each state's direction signs point along (stay where the signs are 0 or
    diagonal): the no-learning table that only follows the broadcast next hop.

    >>> int(sign_actions()[state_index(np.array([[0, 1]]), np.array([0]))[0]])  # north: up
    0
    """
    sx, sy = np.divmod(np.arange(N_STATES) // 16, 3)
    table = np.full(N_STATES, 4, dtype=np.int64)
    for action, (dx, dy) in enumerate(DIRECTION_VECTORS):
        table[(sx - 1 == dx) & (sy - 1 == dy)] = action
    return table


def signs(topology: Topology, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``(k, 2)`` signs of the displacement from each node to its target (-1 target: 0)."""
    delta = topology.xy[np.where(targets >= 0, targets, nodes)] - topology.xy[nodes]
    out = np.sign(delta).astype(np.int64)
    out[np.abs(delta) <= topology.sign_tol] = 0
    return out


def descent_moves(
    topology: Topology, nodes: np.ndarray, dist: np.ndarray, rng: np.random.Generator | None = None
) -> np.ndarray:
    """Per agent, the compass move (0..3) that descends its distance row most, or 4 (stay).

    ``dist`` is ``(k, n)``: row i is agent i's distance field (all ``inf`` for
    no target). Among moves to a strictly closer node the one reaching the
    smallest distance wins; ties go to the first in action order, or to a
    uniformly random one when ``rng`` is given. None descending gives 4.
    """
    k = len(nodes)
    moves = topology.move_table()[nodes, :4]
    d_next = np.where(moves >= 0, dist[np.arange(k)[:, None], np.where(moves >= 0, moves, 0)], np.inf)
    d_here = dist[np.arange(k), nodes]
    d_next = np.where(d_next < d_here[:, None], d_next, np.inf)
    best = d_next == d_next.min(axis=1, keepdims=True)
    pick = np.argmax(best if rng is None else best * rng.random(best.shape), axis=1)
    return np.where(np.isfinite(d_next[np.arange(k), pick]), pick, 4)


def local_bits(
    topology: Topology, nodes: np.ndarray, sensing: Sensing, teammate_arcs: np.ndarray | None = None
) -> np.ndarray:
    """O_local per agent; with teammate sensing, a teammate on the arc of a direction sets its bit.

    ``teammate_arcs`` is an ``(arcs,)`` mask of arcs a teammate holds; by
    default (the grid) the arcs into a node another agent stands on.
    """
    bits = topology.blocked_bits()[nodes]
    if sensing == "static+teammates":
        if teammate_arcs is None:
            occupied = np.zeros(topology.n_nodes, dtype=bool)
            occupied[nodes] = True
            teammate_arcs = occupied[topology.arc_dst]
        arcs = topology.dir_arc[nodes]
        mate = (arcs >= 0) & teammate_arcs[np.maximum(arcs, 0)]
        bits = bits | (mate * (1 << np.arange(4))).sum(axis=1)
    return bits


def state_index(signs: np.ndarray, bits: np.ndarray) -> np.ndarray:
    """The state index of direction signs ``(k, 2)`` and O_local ``bits`` ``(k,)``."""
    return ((signs[:, 0] + 1) * 3 + (signs[:, 1] + 1)) * 16 + bits


def encode(
    topology: Topology,
    nodes: np.ndarray,
    targets: np.ndarray,
    dist: np.ndarray,
    state_kind: StateKind = "target-sign",
    sensing: Sensing = "static",
    *,
    moves: np.ndarray | None = None,
    teammate_arcs: np.ndarray | None = None,
) -> np.ndarray:
    """State index per agent.

    Args:
        nodes: ``(k,)`` agent nodes; targets: ``(k,)`` target node or -1.
        dist: ``(k, n)`` each agent's distance field (used by ``next-hop-sign``).
        moves: ``(k,)`` next-hop move (0–3, 4 for none) where the caller found it on
            another graph (SUMO's turn graph); default: the descent of ``dist``.
        teammate_arcs: see :func:`local_bits`.
    """
    if state_kind == "target-sign":
        s = signs(topology, nodes, targets)
    elif state_kind == "next-hop-sign":
        move = descent_moves(topology, nodes, dist) if moves is None else moves
        s = np.vstack([DIRECTION_VECTORS, [[0, 0]]])[move]
        s[targets < 0] = 0
    else:
        raise ValueError(f"unknown state kind {state_kind!r}; valid: {', '.join(STATE_KINDS)}")
    return state_index(s, local_bits(topology, nodes, sensing, teammate_arcs))


def encode_one(
    topology: Topology,
    node: int,
    target: int,
    state_kind: StateKind = "target-sign",
    sensing: Sensing = "static",
    *,
    move: int = 4,
    teammate_arcs: Container[int] = frozenset(),
) -> int:
    """The state index of one agent, as :func:`encode` gives it, in plain Python (a SUMO vehicle
    decides alone, and numpy's per-call cost would dominate on one element).

    ``move`` is the next-hop move (0–3, 4 for none; ``next-hop-sign``) and
    ``teammate_arcs`` the arcs a teammate holds; ``target`` -1 gives signs 0.
    """
    if state_kind == "target-sign":
        sx = sy = 0
        if target >= 0:
            (x0, y0), (x1, y1) = topology.xy[node].tolist(), topology.xy[target].tolist()
            tol = topology.sign_tol
            sx = 0 if abs(x1 - x0) <= tol else (1 if x1 > x0 else -1)
            sy = 0 if abs(y1 - y0) <= tol else (1 if y1 > y0 else -1)
    elif state_kind == "next-hop-sign":
        sx, sy = DIRECTION_VECTORS[move].tolist() if move < 4 and target >= 0 else (0, 0)
    else:
        raise ValueError(f"unknown state kind {state_kind!r}; valid: {', '.join(STATE_KINDS)}")
    bits = int(topology.blocked_bits()[node])
    if sensing == "static+teammates":
        for d, arc in enumerate(topology.dir_arc[node].tolist()):
            if arc >= 0 and arc in teammate_arcs:
                bits |= 1 << d
    return ((sx + 1) * 3 + (sy + 1)) * 16 + bits
