"""The pgmarl executors' edge-by-edge decision, compiled (numba): the same choices as the Python path.

:meth:`QController.decide <pgmarl_sumo.sumo.controllers.QController.decide>` runs
either the readable Python methods of the controllers (``step``, ``fallback``,
``choose``, ``sense``, ``wish``; :class:`~pgmarl_sumo.sumo.env.SumoFleetEnv`
overrides them) or :func:`decide` here, which repeats them step by step: the
closures a vehicle goes by (the truth at the junction ahead, elsewhere the
platform's mask), the teammates' claims, the loop memory (an epoch stamp per
vehicle and arc) and the random stream (five draws per Q choice, taken in order
from a block the caller drew from the same generator). A test runs both paths on
random fleet states and compares every decision and the draws used. Compiled code
is cached on disk; numba freezes the imported constants into it.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.core.jit import cached_njit
from pgmarl_sumo.core.observation import STATE_KINDS
from pgmarl_sumo.core.topology import DIRECTION_VECTORS

#: the kernel's ``kind`` argument: the state kind's index in ``STATE_KINDS``
TARGET_SIGN = STATE_KINDS.index("target-sign")
#: the most draws one decision takes: five per choice, at most four choices
MAX_DRAWS = 20


@cached_njit
def _claimed(b, v, arc, route_end, parked):
    """Whether a fleet vehicle other than v, moving, is on arc b or has it as its route's last arc."""
    if b < 0:
        return False
    for w in range(arc.size):
        if w != v and arc[w] >= 0 and not parked[w] and (arc[w] == b or route_end[w] == b):
            return True
    return False


@cached_njit
def _fallback(a, avoid, closed, indptr, indices, to_task):
    """The open exit of arc a nearest the target (first of equals; ``avoid`` left out where a has
    more than one exit), else its first exit, else -1."""
    n = indptr[a + 1] - indptr[a]
    first, best, best_cost = -1, -1, np.inf
    for i in range(indptr[a], indptr[a + 1]):
        b = indices[i]
        if n > 1 and b == avoid:
            continue
        if first < 0:
            first = b
        if not closed[b] and (best < 0 or to_task[b] < best_cost):
            best, best_cost = b, to_task[b]
    return first if best < 0 else best


@cached_njit
def _sign(delta, tol):
    if abs(delta) <= tol:
        return 0
    return 1 if delta > 0 else -1


@cached_njit
def _step(v, a, t_arc, net, seen_closed, fleet, policy, memory, draws, cursor):
    """The arc vehicle v takes after arc a (``EdgeController.step`` with ``QController.choose``)."""
    dst, src, indptr, indices, compass, dir_arc, xy, sign_tol, step_cost, to_task = net
    closed_known, closed_truth, bits_known, bits_truth, has_truth = seen_closed
    arc, route_end, parked, target = fleet
    q, use_table, yielding, kind, teammates = policy
    stamp, epoch, last_target = memory
    u = dst[a]
    own = has_truth and arc[v] >= 0 and dst[arc[v]] == u
    closed = closed_truth if own else closed_known
    arcs = np.empty(4, dtype=np.int64)
    for d in range(4):
        b = compass[a, d]
        arcs[d] = -1 if b >= 0 and closed[b] else b
    if src[t_arc] == u and not closed[t_arc] \
            and not (yielding and _claimed(t_arc, v, arc, route_end, parked)):
        for i in range(indptr[a], indptr[a + 1]):
            if indices[i] == t_arc:
                return t_arc
    nxt = _fallback(a, -1, closed, indptr, indices, to_task)
    feasible, listed = False, False
    for d in range(4):
        feasible |= arcs[d] >= 0
        listed |= arcs[d] == nxt
    if not (feasible and listed):
        return nxt
    # QController.sense: the cost of each feasible move to the task edge, the best move, the state
    cost = np.empty(4)
    hop = 0
    for d in range(4):
        cost[d] = step_cost[arcs[d]] + to_task[arcs[d]] if arcs[d] >= 0 else np.inf
        if cost[d] < cost[hop]:
            hop = d
    if kind == TARGET_SIGN:
        t_node = src[t_arc]
        sx, sy = _sign(xy[t_node, 0] - xy[u, 0], sign_tol), _sign(xy[t_node, 1] - xy[u, 1], sign_tol)
    elif np.isfinite(cost[hop]):
        sx, sy = DIRECTION_VECTORS[hop, 0], DIRECTION_VECTORS[hop, 1]
    else:
        sx, sy = 0, 0
    bits = bits_truth[u] if own else bits_known[u]
    busy = np.zeros(4, dtype=np.bool_)
    for d in range(4):
        busy[d] = _claimed(arcs[d], v, arc, route_end, parked)
        if teammates and dir_arc[u, d] >= 0 and _claimed(dir_arc[u, d], v, arc, route_end, parked):
            bits |= 1 << d
    s = ((sx + 1) * 3 + (sy + 1)) * 16 + bits
    # QController.wish: the table's best move, ties at random (core.qtable.greedy_action)
    wish = hop
    if use_table:
        row = q[v % q.shape[0], s]
        draw = draws[cursor[0]:cursor[0] + 5]
        cursor[0] += 5
        best = row.max()
        wish, key = 0, draw[0] if row[0] == best else 0.0
        for i in range(1, 5):
            k = draw[i] if row[i] == best else 0.0
            if k > key:
                wish, key = i, k
    # QController.choose: the loop rule, then yielding
    if last_target[v] != target[v]:
        last_target[v] = target[v]
        epoch[v] += 1
    fresh = np.zeros(4, dtype=np.bool_)
    for d in range(4):
        fresh[d] = arcs[d] >= 0 and stamp[v, arcs[d]] != epoch[v]
    pick = wish if wish < 4 and fresh[wish] else hop
    if yielding and busy[pick]:
        free = -1
        for d in range(4):
            if fresh[d] and not busy[d] and (free < 0 or cost[d] < cost[free]):
                free = d
        if free >= 0:
            pick = free
    if arcs[pick] >= 0:
        stamp[v, arcs[pick]] = epoch[v]
    return arcs[pick]


@cached_njit
def decide(v, lookahead_m, length, net, seen_closed, fleet, policy, memory, draws, cursor, task_arc):
    """``EdgeController.decide`` for vehicle v: ``(route, detour, choices)`` as arc arrays (an empty
    route parks the vehicle; an empty detour: none). A Q choice takes the next five of ``draws``
    from ``cursor[0]`` on (at most :data:`MAX_DRAWS` a decision)."""
    dst, indptr, indices = net[0], net[2], net[3]
    closed_known, closed_truth, has_truth = seen_closed[0], seen_closed[1], seen_closed[4]
    arc = fleet[0]
    route = np.empty(6, dtype=np.int64)
    route[0], n, choices = arc[v], 1, 0
    while True:
        nxt = _step(v, route[n - 1], task_arc, net, seen_closed, fleet, policy, memory, draws, cursor)
        choices += 1
        if nxt < 0:
            break
        route[n] = nxt
        n += 1
        if nxt == task_arc or length[nxt] >= lookahead_m or n > 4:
            break
    if n == 1:
        return route[:0], route[:0], choices
    detour = route[:0]
    if route[n - 1] == task_arc:
        a = route[n - 2]
        own = has_truth and arc[v] >= 0 and dst[arc[v]] == dst[a]
        detour = route[:n].copy()
        detour[n - 1] = _fallback(a, task_arc, closed_truth if own else closed_known, indptr, indices,
                                  net[9])
    return route[:n], detour, choices
