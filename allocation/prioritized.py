"""Prioritized planning with a space-time reservation table (Silver 2005, CA*).

Agents plan one after another, in priority order, a shortest path in (node, time)
that avoids every earlier agent's vertex and swap reservations; an agent at its
goal at T reserves it to the horizon, one without a goal reserves its start.
Incomplete: an agent that finds no path becomes stationary and planning restarts
with it (:attr:`Plan.stuck` says who); the result is always conflict-free. Pure
functions over a move table ``moves[node, action]`` (``-1`` blocked; action 4 stays).

>>> moves = np.array([[-1, -1, -1, 1, 0], [-1, -1, 0, 2, 1], [-1, -1, 1, -1, 2]])
>>> plan_prioritized(moves, np.array([0]), np.array([2]), horizon=4).paths.tolist()
[[0, 1, 2, 2, 2]]
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Plan(NamedTuple):
    """Paths ``(k, horizon + 1)`` (node of each agent at t = 0…horizon) and who is stuck."""

    paths: np.ndarray
    #: the agent had a goal but found no path: it waits in place
    stuck: np.ndarray


class Reservations:
    """Space-time reservation table over ``n`` nodes and ``horizon + 1`` time steps.

    ``vertex[t, v]``: someone is at v at time t; ``next_of[t, v]``: where the
    agent at v at time t is at t + 1 (-1 none), which encodes edge reservations.
    """

    def __init__(self, n_nodes: int, horizon: int) -> None:
        self.horizon = horizon
        self.vertex = np.zeros((horizon + 1, n_nodes), dtype=bool)
        self.next_of = np.full((horizon, n_nodes), -1, dtype=np.int64)

    def reserve(self, path: np.ndarray) -> None:
        """Reserve a full path ``(horizon + 1,)`` of nodes."""
        t = np.arange(self.horizon + 1)
        self.vertex[t, path] = True
        self.next_of[t[:-1], path[:-1]] = path[1:]

    def last_use(self, node: int) -> int:
        """Last time step ``node`` is reserved, -1 if never."""
        used = np.flatnonzero(self.vertex[:, node])
        return int(used[-1]) if used.size else -1


def space_time_path(
    moves: np.ndarray, start: int, goal: int, table: Reservations
) -> np.ndarray | None:
    """Earliest-arrival path from ``start`` to ``goal`` avoiding ``table``; ``None`` if none.

    Breadth-first over time layers (all of a layer's nodes at once). The goal
    counts as reached at time t only if nobody uses it at t or later, so the
    agent can stay there to the horizon; the returned ``(horizon + 1,)`` path
    does so.
    """
    n = moves.shape[0]
    horizon = table.horizon
    free_from = table.last_use(goal) + 1
    parents = np.full((horizon + 1, n), -1, dtype=np.int64)
    frontier = np.array([start], dtype=np.int64)
    parents[0, start] = start
    for t in range(horizon + 1):
        if t >= free_from and parents[t, goal] >= 0:
            path = np.full(horizon + 1, goal, dtype=np.int64)
            v = goal
            for s in range(t, 0, -1):
                path[s] = v
                v = parents[s, v]
            path[0] = start
            return path
        if t == horizon or frontier.size == 0:
            return None
        src = np.repeat(frontier, moves.shape[1])
        dst = moves[frontier].ravel()
        ok = dst >= 0
        src, dst = src[ok], dst[ok]
        ok = ~table.vertex[t + 1, dst] & (table.next_of[t, dst] != src)
        src, dst = src[ok], dst[ok]
        dst, first = np.unique(dst, return_index=True)
        parents[t + 1, dst] = src[first]
        frontier = dst
    return None


def plan_prioritized(
    moves: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    horizon: int,
    order: np.ndarray | None = None,
) -> Plan:
    """Conflict-free paths for every agent, planned in ``order`` (default: index order).

    Args:
        moves: ``(n, 5)`` next node per action, -1 blocked.
        starts: ``(k,)`` distinct start nodes.
        goals: ``(k,)`` goal node per agent, -1 for none (stays put).
        horizon: time steps planned.
        order: agent indices, highest priority first.
    """
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    k = starts.size
    order = np.arange(k) if order is None else np.asarray(order, dtype=np.int64)
    stationary = goals < 0
    while True:
        table = Reservations(moves.shape[0], horizon)
        paths = np.repeat(starts[:, None], horizon + 1, axis=1)
        for i in np.flatnonzero(stationary):
            table.reserve(paths[i])
        failed = -1
        for i in order:
            if stationary[i]:
                continue
            path = space_time_path(moves, int(starts[i]), int(goals[i]), table)
            if path is None:
                failed = int(i)
                break
            paths[i] = path
            table.reserve(path)
        if failed < 0:
            return Plan(paths, stationary & (goals >= 0))
        stationary[failed] = True
