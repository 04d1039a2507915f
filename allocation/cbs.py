"""Conflict-based search (Sharon et al. 2015) and its bounded-suboptimal form, ECBS (Barer et al. 2014).

One *leg* of a task-visiting fleet: agent i starts at ``starts[i]`` and must visit
``goals[i]`` (``-1``: parked). Moves are synchronous over a move table
``moves[node, action]`` (next node, ``-1`` blocked; action 4 stays); no two agents
share a node or swap. Sum of costs: a step costs 1 until the agent has visited its
goal, then each move costs 1 and waiting is free (a parked agent may be asked to
step aside). With ``weight = 1`` the plan is optimal (CBS with the bypass of
Boyarski et al. 2015); with ``w > 1`` the low level is a focal search and the plan
costs at most w times the optimum (BCBS(1, w)). ``max_nodes`` and ``max_seconds``
bound the effort (status ``"budget"``). Pure functions; ``docs/grid.md`` has more.

A T junction: nodes 0-1-2 in a row, node 3 below 1. Agent 0 goes from 0 to
2 while the parked agent 1 steps down out of its way (cost 2 + 1):

>>> moves = np.array([[-1, -1, -1, 1, 0], [-1, 3, 0, 2, 1], [-1, -1, 1, -1, 2], [1, -1, -1, -1, 3]])
>>> r = conflict_based_search(moves, np.array([0, 1]), np.array([2, -1]), horizon=4)
>>> r.status, r.cost, r.paths.tolist()
('optimal', 3, [[0, 1, 2, 2, 2], [1, 3, 3, 3, 3]])
"""

from __future__ import annotations

import heapq
import itertools
import time
from typing import Literal, NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

Status = Literal["optimal", "bounded", "budget", "infeasible"]


class MAPFResult(NamedTuple):
    """Outcome of one search.

    ``paths`` is ``(k, horizon + 1)`` (node of each agent at t = 0…horizon) or
    ``None``; ``cost`` its sum of costs (-1 without paths); ``lower_bound`` a
    proven lower bound on the optimal cost; ``nodes`` constraint-tree nodes
    expanded; ``status`` ``optimal`` (weight 1), ``bounded`` (cost ≤ weight ×
    optimum), ``budget`` or ``infeasible`` (no plan within the horizon).
    """

    paths: np.ndarray | None
    cost: int
    lower_bound: float
    nodes: int
    status: Status


class _Constraints(NamedTuple):
    vertex: frozenset  # (t, node): not at node at time t
    edge: frozenset  # (t, u, v): not moving u→v between t and t + 1


_NONE = _Constraints(frozenset(), frozenset())


def goal_distances(moves: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """``(k, n)`` hop distance from every node to each goal (rows of ``-1`` goals: 0)."""
    n = moves.shape[0]
    src = np.repeat(np.arange(n), moves.shape[1])
    dst = moves.ravel()
    keep = (dst >= 0) & (dst != src)
    graph = csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(n, n))
    out = np.zeros((goals.size, n))
    has = goals >= 0
    if has.any():
        out[has] = np.atleast_2d(shortest_path(graph.T.tocsr(), unweighted=True, indices=goals[has]))
    return out


class _Occupancy:
    """Where the other agents are: counts per (t, node) and who moves where, for conflict counts."""

    def __init__(self, paths: np.ndarray, skip: int, n_nodes: int) -> None:
        others = np.delete(paths, skip, axis=0)
        steps = paths.shape[1]
        self.count = np.zeros((steps, n_nodes), dtype=np.int64)
        t = np.broadcast_to(np.arange(steps), others.shape)
        here = others >= 0  # -1: an agent that has left at its goal is nowhere
        np.add.at(self.count, (t[here], others[here]), 1)
        t = t[:, :-1]
        u, v = others[:, :-1], others[:, 1:]
        moving = (u != v) & (u >= 0) & (v >= 0)
        self.moves = set(zip(t[moving].tolist(), u[moving].tolist(), v[moving].tolist(), strict=True))

    def conflicts(self, t: int, u: int, v: int) -> int:
        """Conflicts of the step u (time t) → v (time t + 1) with the other agents."""
        return int(self.count[t + 1, v]) + ((t, v, u) in self.moves)


def _space_time_search(
    moves: np.ndarray,
    start: int,
    goal: int,
    dist: np.ndarray,
    horizon: int,
    constraints: _Constraints = _NONE,
    occupancy: _Occupancy | None = None,
    weight: float = 1.0,
    leaves: bool = False,
    tie_cost: np.ndarray | None = None,
) -> tuple[np.ndarray, int, float] | None:
    """One agent's path under ``constraints``: ``(path, cost, lower_bound)`` or ``None``.

    A focal search over (node, time, goal visited): among open states whose
    f = g + h is within ``weight`` of the smallest, the one with fewest
    conflicts against ``occupancy`` (then the smallest f, then the smallest sum of
    ``tie_cost`` over the nodes entered, then the largest g) is expanded; with
    ``weight = 1`` this is A* with these tie-breaks and the path is optimal.
    ``h`` is the hop distance to the goal (0 once visited). An agent that
    ``leaves`` is gone from its goal on arrival (``-1`` for the rest of the path).
    """
    latest: dict[int, int] = {}
    for t, v in constraints.vertex:
        latest[v] = max(latest.get(v, -1), t)
    vcons, econs = constraints.vertex, constraints.edge
    if (0, start) in vcons:
        return None
    seen0 = goal < 0 or start == goal
    tie = itertools.count()
    # state -> (g, conflicts, tie cost, parent state); a state is (t, node, visited)
    best: dict[tuple, tuple[int, int, int, tuple | None]] = {}
    closed: dict[tuple, int] = {}
    open_f: list = []  # (f, tie, state, g) — every open entry
    pending: list = []  # (f, tie, state, g, c, tc) — open, not yet in focal
    focal: list = []  # (c, f, tc, -g, tie, state)

    def h(v: int, visited: bool) -> int:
        return 0 if visited else int(dist[v])

    def push(state: tuple, g: int, c: int, tc: int, parent: tuple | None) -> None:
        old = best.get(state)
        if old is not None and old[:3] <= (g, c, tc):
            return
        best[state] = (g, c, tc, parent)
        f = g + h(state[1], state[2])
        k = next(tie)
        heapq.heappush(open_f, (f, k, state, g))
        heapq.heappush(pending, (f, k, state, g, c, tc))

    def live(state: tuple, g: int) -> bool:
        return best[state][0] == g and closed.get(state, 1 << 60) > g

    push((0, start, seen0), 0, 0, 0, None)
    while True:
        while open_f and not live(open_f[0][2], open_f[0][3]):
            heapq.heappop(open_f)
        if not open_f:
            return None
        fmin = open_f[0][0]
        while pending and pending[0][0] <= weight * fmin:
            f, k, state, g, c, tc = heapq.heappop(pending)
            if live(state, g) and best[state][1:3] == (c, tc):
                heapq.heappush(focal, (c, f, tc, -g, k, state))
        c, f, tc, neg_g, _, state = heapq.heappop(focal)
        g = -neg_g
        if not live(state, g) or best[state][1:3] != (c, tc):
            continue
        closed[state] = g
        t, v, visited = state
        if visited and (leaves or latest.get(v, -1) <= t):
            path = np.full(horizon + 1, -1 if leaves else v, dtype=np.int64)
            s: tuple | None = state
            while s is not None:
                path[s[0]] = s[1]
                s = best[s][3]
            return path, path_cost(path, goal), float(fmin)
        if t == horizon:
            continue
        for w in moves[v]:
            w = int(w)
            if w < 0 or (t + 1, w) in vcons or (t, v, w) in econs:
                continue
            now = visited or w == goal
            if not now and dist[w] > horizon - t - 1:
                continue
            step = 0 if visited and w == v else 1
            extra = occupancy.conflicts(t, v, w) if occupancy is not None else 0
            tied = 0 if tie_cost is None else int(tie_cost[w])
            push((t + 1, w, now), g + step, c + extra, tc + tied, state)


def path_cost(path: np.ndarray, goal: int) -> int:
    """Cost of one path: arrival time at ``goal`` plus the moves made after it (``goal`` -1: none;
    a node -1: the agent has left)."""
    path = np.asarray(path)
    hit = np.flatnonzero(path == goal) if goal >= 0 else np.array([0])
    if hit.size == 0:
        raise ValueError(f"the path never visits its goal {goal}")
    arrival = int(hit[0])
    u, v = path[arrival:-1], path[arrival + 1:]
    return arrival + int(((u != v) & (u >= 0) & (v >= 0)).sum())


def conflicts(paths: np.ndarray) -> tuple[int, tuple | None]:
    """Number of (agent pair, time) conflicts and the earliest one.

    The earliest is ``("vertex", i, j, node, t)`` or ``("edge", i, j, u, v, t)``
    (i at u and j at v at time t swap), a vertex conflict first at equal t;
    ``None`` without conflicts.
    """
    k = paths.shape[0]
    if k < 2:
        return 0, None
    i, j = np.triu_indices(k, 1)
    vertex = (paths[i] == paths[j]) & (paths[i] >= 0)  # -1: gone, nowhere
    a, b = paths[:, :-1], paths[:, 1:]
    swap = (a[i] == b[j]) & (b[i] == a[j]) & (a[i] != b[i]) & (a[i] >= 0) & (b[i] >= 0)
    n = int(vertex.sum() + swap.sum())
    if n == 0:
        return 0, None
    tv = np.where(vertex.any(axis=1), vertex.argmax(axis=1), paths.shape[1])
    ts = np.where(swap.any(axis=1), swap.argmax(axis=1), paths.shape[1])
    if tv.min() <= ts.min():
        p = int(tv.argmin())
        t = int(tv[p])
        return n, ("vertex", int(i[p]), int(j[p]), int(paths[i[p], t]), t)
    p = int(ts.argmin())
    t = int(ts[p])
    return n, ("edge", int(i[p]), int(j[p]), int(paths[i[p], t]), int(paths[j[p], t]), t)


class _Node(NamedTuple):
    cost: int
    lower_bound: float
    conflicts: int
    first: tuple | None
    paths: np.ndarray
    costs: tuple[int, ...]
    bounds: tuple[float, ...]
    constraints: tuple[_Constraints, ...]


def conflict_based_search(
    moves: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    horizon: int,
    *,
    weight: float = 1.0,
    max_nodes: int = 2000,
    max_seconds: float | None = None,
    dist: np.ndarray | None = None,
    leave_at_goal: bool = False,
    tie_cost: np.ndarray | None = None,
) -> MAPFResult:
    """Conflict-free paths of minimum sum of costs (``weight`` 1) or within ``weight`` of it.

    Args:
        moves: ``(n, 5)`` next node per action, -1 blocked.
        starts: ``(k,)`` distinct start nodes.
        goals: ``(k,)`` node each agent must visit, -1 for none (parked).
        horizon: time steps planned.
        weight: suboptimality bound w ≥ 1 (a focal low level for w > 1).
        max_nodes: constraint-tree nodes expanded before giving up.
        max_seconds: wall-time budget (``None``: none).
        dist: ``(k, n)`` hop distance from every node to each agent's goal, if known
            (rows of parked agents are not read); computed otherwise.
        leave_at_goal: an agent with a goal is gone on arrival (its path is -1 from the next
            step: no conflicts, no cost), as one that is handed a new task at once would be; a
            caller must replan when the first agent arrives.
        tie_cost: ``(n,)`` non-negative integers: among paths as cheap and with as few
            conflicts, the one whose nodes sum to the least is preferred (e.g. the distance to
            the nearest open task: a path past tasks, done by whoever visits them, and near
            the ones still to hand out).
    """
    if weight < 1:
        raise ValueError(f"weight must be >= 1, not {weight}")
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    k = starts.size
    deadline = None if max_seconds is None else time.perf_counter() + max_seconds
    dist = goal_distances(moves, goals) if dist is None else dist
    leaves = (goals >= 0) & leave_at_goal
    paths = np.repeat(starts[:, None], horizon + 1, axis=1)
    costs, bounds = [], []
    for i in range(k):  # ties go towards fewer conflicts with the agents planned before this one
        found = _space_time_search(moves, int(starts[i]), int(goals[i]), dist[i], horizon,
                                   occupancy=_Occupancy(paths[:i + 1], i, moves.shape[0]), weight=weight,
                                   leaves=bool(leaves[i]), tie_cost=tie_cost)
        if found is None:
            return MAPFResult(None, -1, np.inf, 0, "infeasible")
        paths[i], cost, lb = found
        costs.append(cost)
        bounds.append(lb)
    root = _Node(sum(costs), sum(bounds), *conflicts(paths), paths, tuple(costs),
                 tuple(bounds), (_NONE,) * k)
    open_: list[_Node] = [root]
    expanded = 0
    while open_:
        if expanded >= max_nodes or (deadline is not None and time.perf_counter() > deadline):
            return MAPFResult(None, -1, min(n.lower_bound for n in open_), expanded, "budget")
        lb = min(n.lower_bound for n in open_)
        pick = min(open_, key=lambda n: (n.cost, n.conflicts))
        open_.remove(pick)
        if pick.first is None:
            status: Status = "optimal" if weight == 1 else "bounded"
            return MAPFResult(pick.paths, pick.cost, lb, expanded, status)
        expanded += 1
        children = [_replan(pick, agent, extra, moves, starts, goals, dist, horizon, weight, leaves, tie_cost)
                    for agent, extra in _branches(pick.first)]
        children = [c for c in children if c is not None]
        bypass = [c for c in children if c.cost <= pick.cost and c.conflicts < pick.conflicts]
        if bypass:  # a child as cheap with fewer conflicts: take its paths, do not branch
            better = min(bypass, key=lambda c: c.conflicts)
            open_.append(better._replace(constraints=pick.constraints, bounds=pick.bounds,
                                         lower_bound=pick.lower_bound))
        else:
            open_.extend(children)
    return MAPFResult(None, -1, np.inf, expanded, "infeasible")


def _branches(conflict: tuple) -> list[tuple[int, tuple[str, tuple]]]:
    if conflict[0] == "vertex":
        _, i, j, node, t = conflict
        return [(i, ("vertex", (t, node))), (j, ("vertex", (t, node)))]
    _, i, j, u, v, t = conflict
    return [(i, ("edge", (t, u, v))), (j, ("edge", (t, v, u)))]


def _replan(node: _Node, agent: int, extra: tuple[str, tuple], moves: np.ndarray, starts: np.ndarray,
            goals: np.ndarray, dist: np.ndarray, horizon: int, weight: float,
            leaves: np.ndarray, tie_cost: np.ndarray | None) -> _Node | None:
    old = node.constraints[agent]
    kind, item = extra
    cons = (_Constraints(old.vertex | {item}, old.edge) if kind == "vertex"
            else _Constraints(old.vertex, old.edge | {item}))
    occ = _Occupancy(node.paths, agent, moves.shape[0])
    found = _space_time_search(moves, int(starts[agent]), int(goals[agent]), dist[agent], horizon,
                               cons, occ, weight, bool(leaves[agent]), tie_cost)
    if found is None:
        return None
    path, cost, lb = found
    paths = node.paths.copy()
    paths[agent] = path
    costs = node.costs[:agent] + (cost,) + node.costs[agent + 1:]
    bounds = node.bounds[:agent] + (lb,) + node.bounds[agent + 1:]
    constraints = node.constraints[:agent] + (cons,) + node.constraints[agent + 1:]
    return _Node(sum(costs), sum(bounds), *conflicts(paths), paths, costs, bounds, constraints)
