"""Compiled training and evaluation episodes (numba): the computation of the pure-Python paths, bit for bit.

:func:`episode` and :func:`train_pool` train (a whole training on a
:class:`~pgmarl_sumo.grid.training.PoolSampler` in one call), :func:`evaluate` runs
one recorded episode of ``greedy``, ``hungarian-bfs`` or Q-tables; both repeat the
reference (:class:`~pgmarl_sumo.grid.fleet.FleetEnv` and
:func:`~pgmarl_sumo.grid.episode.run_episode_python`) exactly: the same random
draws, the same floating-point order, scipy's assignment solver ported. Every
compiled function lives in this one file because numba's on-disk cache is per
source file: a call into another file would keep a stale copy of it. Distance
fields come from one lazily filled table per topology and closure state
(:func:`distance_table`). ``docs/grid.md`` lists what is repeated and how.
"""

from __future__ import annotations

import time
import weakref

import numpy as np
from numba import objmode

from pgmarl_sumo.allocation.routing import distances_to
from pgmarl_sumo.core.jit import cached_njit
from pgmarl_sumo.core.observation import SENSINGS, STATE_KINDS
from pgmarl_sumo.core.rewards import SHAPINGS, RewardConfig
from pgmarl_sumo.core.topology import DOWN, LEFT, RIGHT, STAY, UP, Topology

#: Topologies with more nodes get their fields per episode instead of a cached table.
MAX_TABLE_NODES = 2048
_DX = np.array([0, 0, -1, 1], dtype=np.int64)
_DY = np.array([1, -1, 0, 0], dtype=np.int64)
_tables: weakref.WeakKeyDictionary[Topology, tuple[int, np.ndarray, np.ndarray]] = (
    weakref.WeakKeyDictionary()
)


def supports(state_kind: str, sensing: str, rewards: RewardConfig) -> bool:
    """Whether :func:`episode` implements this observation and shaping."""
    return state_kind in STATE_KINDS and sensing in SENSINGS and rewards.shaping in SHAPINGS


def distance_table(topology: Topology, nodes: np.ndarray) -> np.ndarray:
    """``(len(nodes), n)`` hop distances from every node to each of ``nodes`` (closure-aware).

    Rows are those :class:`~pgmarl_sumo.core.potentials.Potentials` computes; they
    are kept per topology and closure version and computed once per node.
    """
    n = topology.n_nodes
    if n > MAX_TABLE_NODES:
        return distances_to(topology.graph(), nodes, unweighted=True)
    hit = _tables.get(topology)
    if hit is None or hit[0] != topology.version:
        hit = (topology.version, np.full((n, n), np.nan), np.zeros(n, dtype=bool))
        _tables[topology] = hit
    _, table, have = hit
    missing = np.unique(nodes[~have[nodes]])
    if missing.size:
        table[missing] = distances_to(topology.graph(), missing, unweighted=True)
        have[missing] = True
    return table[nodes]


# --- exact ports of library routines (each tested against the library) ----------------------


@cached_njit
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's summation of ``a[lo:lo + n]`` for ``n <= 128``: eight running sums."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r = a[lo:lo + 8].copy()
    i = 8
    while i < n - n % 8:
        for k in range(8):
            r[k] += a[lo + i + k]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@cached_njit
def _pairwise_sum(a: np.ndarray) -> float:
    """``a.sum()`` as numpy computes it: blocks of up to 128 added pairwise.

    numpy halves a longer range (the first half a multiple of 8) and adds the
    two sums; this walks the same tree with an explicit stack.
    """
    if a.size <= 128:
        return _block_sum(a, 0, a.size)
    depth = 64
    los, ns = np.empty(depth, dtype=np.int64), np.empty(depth, dtype=np.int64)
    halves, left = np.zeros(depth, dtype=np.int64), np.empty(depth)
    sp, los[0], ns[0], halves[0] = 0, 0, a.size, 0
    have, val = False, 0.0
    while True:
        if not have:
            if ns[sp] <= 128:
                val, have = _block_sum(a, los[sp], ns[sp]), True
            else:
                n2 = ns[sp] // 2
                n2 -= n2 % 8
                los[sp + 1], ns[sp + 1], halves[sp + 1] = los[sp], n2, 0
                sp += 1
            continue
        if sp == 0:
            return val
        sp -= 1
        n2 = ns[sp] // 2
        n2 -= n2 % 8
        if halves[sp] == 0:
            left[sp], halves[sp], have = val, 1, False
            los[sp + 1], ns[sp + 1], halves[sp + 1] = los[sp] + n2, ns[sp] - n2, 0
            sp += 1
        else:
            val = left[sp] + val


@cached_njit
def _lsa(c, col4row, u, v, spc, path, row4col, sr, sc, remaining) -> None:
    """scipy's ``linear_sum_assignment`` of finite ``c`` (rows ≤ columns) into ``col4row``.

    The other arguments are work arrays of at least ``c.shape[1]`` entries.
    """
    nr, nc = c.shape
    u[:nr] = 0.0
    v[:nc] = 0.0
    path[:nc] = -1
    col4row[:nr] = -1
    row4col[:nc] = -1
    for cur in range(nr):
        # shortest augmenting path from row cur
        min_val = 0.0
        num = nc
        for it in range(nc):
            remaining[it] = nc - it - 1
        sr[:nr] = False
        sc[:nc] = False
        spc[:nc] = np.inf
        sink, i = -1, cur
        while sink == -1:
            index, lowest = -1, np.inf
            sr[i] = True
            for it in range(num):
                j = remaining[it]
                r = min_val + c[i, j] - u[i] - v[j]
                if r < spc[j]:
                    path[j] = i
                    spc[j] = r
                if spc[j] < lowest or (spc[j] == lowest and row4col[j] == -1):
                    lowest = spc[j]
                    index = it
            min_val = lowest
            j = remaining[index]
            if row4col[j] == -1:
                sink = j
            else:
                i = row4col[j]
            sc[j] = True
            num -= 1
            remaining[index] = remaining[num]
        # dual update, then augment
        u[cur] += min_val
        for i in range(nr):
            if sr[i] and i != cur:
                u[i] += min_val - spc[col4row[i]]
        for j in range(nc):
            if sc[j]:
                v[j] -= min_val - spc[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            col4row[i], j = j, col4row[i]
            if i == cur:
                break


@cached_njit
def _choice(rng, pop, idx, hash_set) -> None:
    """``rng.choice(pop, idx.size, replace=False)`` into ``idx``, as numpy draws it.

    numpy's Floyd sampling with an open-addressing hash set (``hash_set``: a
    power of two at least ``1.2 * idx.size`` entries), then a Fisher–Yates
    shuffle; numpy takes this route unless ``pop > 10000`` and
    ``idx.size > pop // 50``.
    """
    size = idx.size
    mask = hash_set.size - 1
    hash_set[:] = -1
    for j in range(pop - size, pop):
        val = 0 if j == 0 else rng.integers(0, j + 1)
        loc = val & mask
        while hash_set[loc] != -1 and hash_set[loc] != val:
            loc = (loc + 1) & mask
        if hash_set[loc] == -1:
            hash_set[loc] = val
            idx[j - pop + size] = val
        else:
            loc = j & mask
            while hash_set[loc] != -1:
                loc = (loc + 1) & mask
            hash_set[loc] = j
            idx[j - pop + size] = j
    for i in range(size - 1, 0, -1):
        j = rng.integers(0, i + 1)
        idx[i], idx[j] = idx[j], idx[i]


# --- the episode -------------------------------------------------------------------------------


@cached_njit
def _start(agents, task_nodes, n_nodes):
    """An episode's start: positions, remaining tasks, the task index at each node (-1 none), targets
    (none yet) and :func:`_assign`'s work arrays."""
    k, n_tasks = agents.size, task_nodes.size
    task_at = np.full(n_nodes, -1, dtype=np.int64)
    for t in range(n_tasks):
        task_at[task_nodes[t]] = t
    size = max(k, n_tasks)
    return (agents.copy(), np.ones(n_tasks, dtype=np.bool_), task_at, np.full(k, -1, dtype=np.int64),
            np.empty(k * n_tasks + 4 * size), np.empty(5 * size, dtype=np.int64),
            np.empty(2 * size, dtype=np.bool_))


@cached_njit
def _move_work(k):
    """:func:`_resolve`'s arrays for ``k`` agents: intended, next, moving, static, blocked, work."""
    return (np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64), np.empty(k, dtype=np.bool_),
            np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_))


@cached_njit
def _assign(field, remaining, pos, targets, work_f, work_i, work_b) -> None:
    """``FleetEnv.assign_targets`` with the ``hungarian`` allocator on BFS costs, in place.

    Work arrays (:func:`_start` makes them): ``work_f`` floats of ``agents * tasks + 4 * size``,
    ``work_i`` ints and ``work_b`` booleans of ``5 * size`` and ``2 * size`` entries
    (``size = max(agents, tasks)``).
    """
    left = work_i[:remaining.size]
    m = 0
    for t in range(remaining.size):
        if remaining[t]:
            left[m] = t
            m += 1
    k = pos.size
    targets[:] = -1
    if m == 0 or k == 0:
        return
    flat = work_f[:k * m]
    n_fin, big = 0, 0.0
    for i in range(k):
        for t in range(m):
            d = field[left[t], pos[i]]
            if np.isfinite(d):
                flat[n_fin] = d
                n_fin += 1
                big = max(big, abs(d))
    if n_fin == 0:
        return
    penalty = _pairwise_sum(flat[:n_fin]) + 1.0 + big * (k * m)
    # scipy solves a tall matrix transposed: rows are then the tasks
    tall = m < k
    nr, nc = (m, k) if tall else (k, m)
    c = work_f[:k * m].reshape((nr, nc))
    for i in range(k):
        for t in range(m):
            d = field[left[t], pos[i]]
            d = d if np.isfinite(d) else penalty
            if tall:
                c[t, i] = d
            else:
                c[i, t] = d
    size = max(k, remaining.size)
    w = k * m
    col4row = work_i[size:2 * size]
    _lsa(c, col4row, work_f[w:w + size], work_f[w + size:w + 2 * size],
         work_f[w + 2 * size:w + 3 * size], work_i[2 * size:3 * size], work_i[3 * size:4 * size],
         work_b[:size], work_b[size:2 * size], work_i[4 * size:5 * size])
    for r in range(nr):
        i, t = (col4row[r], r) if tall else (r, col4row[r])
        if np.isfinite(field[left[t], pos[i]]):
            targets[i] = left[t]


@cached_njit
def _resolve(pos, intended, nxt, moving, static, blocked, block) -> None:
    """:func:`pgmarl_sumo.grid.moves.resolve` into the given output arrays (``block``: work)."""
    k = pos.size
    for i in range(k):
        static[i] = intended[i] < 0
        nxt[i] = pos[i] if static[i] else intended[i]
        moving[i] = nxt[i] != pos[i]
        blocked[i] = False
    while moving.any():
        for i in range(k):
            block[i] = False
            if not moving[i]:
                continue
            count = 0
            for j in range(k):
                if nxt[j] == nxt[i]:
                    count += 1
                if pos[j] == nxt[i] and nxt[j] == pos[i]:
                    block[i] = True
            if count > 1:
                block[i] = True
        if not block.any():
            break
        for i in range(k):
            if block[i]:
                nxt[i] = pos[i]
                moving[i] = False
                blocked[i] = True


@cached_njit
def _sign(delta: float, tol: float) -> int:
    if delta > tol:
        return 1
    if delta < -tol:
        return -1
    return 0


@cached_njit
def _observe(moves, bits, xy, sign_tol, field, task_nodes, pos, targets, next_hop, teammates,
             out) -> None:
    """:func:`pgmarl_sumo.core.observation.encode` of every agent into ``out``."""
    for i in range(pos.size):
        node, tgt = pos[i], targets[i]
        sx = sy = 0
        if tgt >= 0 and next_hop:
            best, pick = np.inf, -1
            here = field[tgt, node]
            for d in range(4):
                m = moves[node, d]
                if m >= 0:
                    dn = field[tgt, m]
                    if dn < here and dn < best:
                        best, pick = dn, d
            if pick >= 0:
                sx, sy = _DX[pick], _DY[pick]
        elif tgt >= 0:
            tn = task_nodes[tgt]
            sx = _sign(xy[tn, 0] - xy[node, 0], sign_tol)
            sy = _sign(xy[tn, 1] - xy[node, 1], sign_tol)
        b = bits[node]
        if teammates:
            for d in range(4):
                m = moves[node, d]
                if m >= 0:
                    for j in range(pos.size):
                        if pos[j] == m:
                            b |= 1 << d
                            break
        out[i] = ((sx + 1) * 3 + (sy + 1)) * 16 + b


@cached_njit
def _q_acts(q, tables, states, rng, first_ties, no_stay, acts) -> None:
    """``QPolicy.act``: each agent's table row at its state, greedy with random ties (the draws
    of ``rng.random((agents, 5))``) or, with ``first_ties``, the first best action (no draws);
    with ``no_stay``, ``stay`` is never best (the ablation's ``LearnedPolicy`` rules). Rows are
    finite (trained, or checked on loading)."""
    k, n_actions = states.size, q.shape[2]
    draws = np.empty((k, n_actions))
    if not first_ties:
        for i in range(k):
            for a in range(n_actions):
                draws[i, a] = rng.random()
    for i in range(k):
        row = q[tables[i], states[i]]
        top = -np.inf
        for a in range(n_actions):
            if not (no_stay and a == STAY):
                top = max(top, row[a])
        best_a, best_v = 0, -1.0
        for a in range(n_actions):
            if row[a] == top and not (no_stay and a == STAY):
                val = 1.0 if first_ties else draws[i, a]
            else:
                val = 0.0
            if val > best_v:
                best_a, best_v = a, val
        acts[i] = best_a


@cached_njit
def _episode(q, tables, moves, bits, xy, sign_tol, task_nodes, field, agents, rng, eps, alpha,
             gamma, max_steps, next_hop, teammates, r_task, r_collision, r_step, eta, shaping,
             r_gamma):
    k, n_tasks = agents.size, task_nodes.size
    n_actions = moves.shape[1]
    pos, remaining, task_at, targets, work_f, work_i, work_b = _start(agents, task_nodes, moves.shape[0])
    _assign(field, remaining, pos, targets, work_f, work_i, work_b)
    states = np.empty(k, dtype=np.int64)
    next_states = np.empty(k, dtype=np.int64)
    _observe(moves, bits, xy, sign_tol, field, task_nodes, pos, targets, next_hop, teammates, states)
    acts = np.empty(k, dtype=np.int64)
    intended, nxt, moving, static, blocked, block = _move_work(k)
    explore = np.empty(k)
    target = np.empty(k, dtype=np.int64)
    before = np.empty(k)
    reward = np.empty(k)
    reached = np.empty(k, dtype=np.bool_)
    inc = np.empty(k)
    t = total_steps = collisions = makespan = done = 0
    ret = 0.0
    while done < n_tasks and t < max_steps:
        # act: greedy with random ties, ε-exploration, agents without a target stay
        # the stream of rng.random((k, 5)), rng.random(k), rng.integers(0, 5, k)
        _q_acts(q, tables, states, rng, False, False, acts)
        for i in range(k):
            explore[i] = rng.random()
        random_acts = rng.integers(0, n_actions, k)
        for i in range(k):
            if explore[i] < eps:
                acts[i] = random_acts[i]
            target[i] = targets[i]
            if target[i] < 0:
                acts[i] = n_actions - 1
            intended[i] = moves[pos[i], acts[i]]
            before[i] = field[target[i], pos[i]] if target[i] >= 0 else 0.0
        # move, mark tasks, reassign
        _resolve(pos, intended, nxt, moving, static, blocked, block)
        t += 1
        completed_any = False
        for i in range(k):
            pos[i] = nxt[i]
            total_steps += moving[i]
            collisions += static[i] + blocked[i]
        for i in range(k):
            hit = task_at[pos[i]]
            completed = hit >= 0 and remaining[hit]
            if completed:
                remaining[hit] = False
                done += 1
                completed_any = True
            reached[i] = target[i] >= 0 and completed and hit == target[i]
            # reward terms in total_reward's order
            if target[i] >= 0:
                after = field[target[i], pos[i]] if not reached[i] else 0.0
                b = before[i]
                finite = np.isfinite(b) and np.isfinite(after)
                if shaping == 0:
                    shape = eta * (b - after)
                elif shaping == 1:
                    shape = eta * (b - r_gamma * after)
                else:
                    shape = 0.0
                collided = 1.0 if static[i] or blocked[i] else 0.0
                reward[i] = (r_task * (1.0 if completed else 0.0) + r_collision * collided
                             + r_step + (shape if finite else 0.0))
            else:
                reward[i] = 0.0
        if done == n_tasks and makespan == 0:
            makespan = t
        if completed_any:
            _assign(field, remaining, pos, targets, work_f, work_i, work_b)
        _observe(moves, bits, xy, sign_tol, field, task_nodes, pos, targets, next_hop, teammates,
                 next_states)
        # Q update: every increment from the old values, then added in agent order
        for i in range(k):
            if target[i] >= 0:
                tb = tables[i]
                boot = 0.0 if reached[i] or done == n_tasks else q[tb, next_states[i]].max()
                inc[i] = alpha * (reward[i] + gamma * boot - q[tb, states[i], acts[i]])
        for i in range(k):
            if target[i] >= 0:
                q[tables[i], states[i], acts[i]] += inc[i]
        states[:] = next_states
        ret += _pairwise_sum(reward)
    finished = done == n_tasks
    return total_steps, collisions, makespan if finished else t, ret, finished


@cached_njit
def _train_pool(q, tables, moves, bits, xy, sign_tol, pool, pool_field, n_tasks, rng, eps, alpha,
                gamma, max_steps, next_hop, teammates, r_task, r_collision, r_step, eta, shaping,
                r_gamma, hash_set, log):
    k = tables.size
    idx = np.empty(k + n_tasks, dtype=np.int64)
    agents = np.empty(k, dtype=np.int64)
    task_nodes = np.empty(n_tasks, dtype=np.int64)
    field = np.empty((n_tasks, pool_field.shape[1]))
    for e in range(eps.size):
        _choice(rng, pool.size, idx, hash_set)
        for i in range(k):
            agents[i] = pool[idx[i]]
        for t in range(n_tasks):
            task_nodes[t] = pool[idx[k + t]]
            field[t] = pool_field[idx[k + t]]
        out = _episode(q, tables, moves, bits, xy, sign_tol, task_nodes, field, agents, rng,
                       eps[e], alpha[e], gamma, max_steps, next_hop, teammates, r_task,
                       r_collision, r_step, eta, shaping, r_gamma)
        log[e, 0], log[e, 1], log[e, 2], log[e, 3], log[e, 4] = out


def pool_supported(topology: Topology, pool: np.ndarray, size: int) -> bool:
    """Whether :func:`train_pool` reproduces ``rng.choice(pool, size, replace=False)`` and its
    distance table ``(pool, nodes)`` stays within :data:`MAX_TABLE_NODES` squared entries."""
    floyd = pool.size <= 10000 or size <= pool.size // 50
    return floyd and pool.size * topology.n_nodes <= MAX_TABLE_NODES**2


def train_pool(
    q: np.ndarray,
    tables: np.ndarray,
    topology: Topology,
    pool: np.ndarray,
    n_tasks: int,
    rng: np.random.Generator,
    eps: np.ndarray,
    alpha: np.ndarray,
    gamma: float,
    max_steps: int,
    state_kind: str,
    sensing: str,
    rewards: RewardConfig,
) -> np.ndarray:
    """``eps.size`` training episodes, each on ``rng.choice(pool, agents + n_tasks, replace=False)``
    (agents first), updating ``q`` in place; returns the ``(episodes, 5)`` results of :func:`episode`.
    """
    pool = np.asarray(pool, dtype=np.int64)
    # numpy's hash set: the power of two above int(1.2 * size)
    hash_set = np.empty(1 << int(1.2 * (tables.size + n_tasks)).bit_length(), dtype=np.int64)
    log = np.empty((eps.size, 5))
    _train_pool(
        q, tables, topology.move_table(), topology.blocked_bits(), topology.xy, topology.sign_tol,
        pool, distance_table(topology, pool), n_tasks, rng,
        np.ascontiguousarray(eps, dtype=np.float64), np.ascontiguousarray(alpha, dtype=np.float64),
        gamma, max_steps, state_kind == "next-hop-sign",
        sensing == "static+teammates", rewards.task, rewards.collision, rewards.step, rewards.eta,
        SHAPINGS.index(rewards.shaping), rewards.gamma, hash_set, log,
    )
    return log


def episode(
    q: np.ndarray,
    tables: np.ndarray,
    topology: Topology,
    agents: np.ndarray,
    tasks: np.ndarray,
    rng: np.random.Generator,
    eps: float,
    alpha: float,
    gamma: float,
    max_steps: int,
    state_kind: str,
    sensing: str,
    rewards: RewardConfig,
) -> tuple[int, int, int, float, bool]:
    """One training episode, updating ``q`` in place.

    Returns ``(total_steps, collisions, makespan, return, success)``, the
    makespan being the step count when the episode was truncated.
    """
    tasks = np.ascontiguousarray(tasks, dtype=np.int64)
    if tasks.size == 0:
        raise ValueError("an episode needs at least one task")
    return _episode(
        q, tables, topology.move_table(), topology.blocked_bits(), topology.xy, topology.sign_tol,
        tasks, distance_table(topology, tasks), np.ascontiguousarray(agents, dtype=np.int64), rng, eps, alpha,
        gamma, max_steps, state_kind == "next-hop-sign", sensing == "static+teammates",
        rewards.task, rewards.collision, rewards.step, rewards.eta, SHAPINGS.index(rewards.shaping),
        rewards.gamma,
    )


# --- evaluation: one episode of a strategy, recorded ------------------------------------------

#: the strategies' acts :func:`evaluate` implements (index = the compiled code's ``kind``)
EVAL_KINDS = ("greedy", "hungarian-bfs", "q-table")
_GREEDY, _DESCENT = 0, 1  # EVAL_KINDS' first two; any other kind is the q-table


@cached_njit
def _nearest(xy, task_nodes, remaining, pos, targets) -> None:
    """``FleetEnv.assign_targets`` with the ``greedy`` allocator on Manhattan costs, in place."""
    for i in range(pos.size):
        best, low = -1, np.inf
        for t in range(task_nodes.size):
            if remaining[t]:
                tn = task_nodes[t]
                c = abs(xy[pos[i], 0] - xy[tn, 0]) + abs(xy[pos[i], 1] - xy[tn, 1])
                if c < low:
                    best, low = t, c
        targets[i] = best


@cached_njit
def _greedy_acts(moves, xy, task_nodes, pos, targets, acts) -> None:
    """``Greedy.act``: the larger axis first, the other reducing axis if the sensor reports it blocked."""
    for i in range(pos.size):
        p = pos[i]
        tn = task_nodes[targets[i]] if targets[i] >= 0 else p
        dx, dy = xy[tn, 0] - xy[p, 0], xy[tn, 1] - xy[p, 1]
        vertical = UP if dy > 0 else DOWN
        horizontal = RIGHT if dx > 0 else LEFT
        if abs(dy) >= abs(dx):
            first, second, second_useful = vertical, horizontal, dx != 0
        else:
            first, second, second_useful = horizontal, vertical, dy != 0
        use_second = moves[p, first] < 0 and second_useful and moves[p, second] >= 0
        act = second if use_second else first
        acts[i] = act if targets[i] >= 0 and (dx != 0 or dy != 0) else STAY


@cached_njit
def _descent_acts(moves, field, pos, targets, rng, acts) -> None:
    """``observation.descent_moves`` with random ties (the draws of ``rng.random((agents, 4))``)."""
    k = pos.size
    draws = np.empty((k, 4))
    for i in range(k):
        for a in range(4):
            draws[i, a] = rng.random()
    d_next = np.empty(4)
    for i in range(k):
        acts[i] = STAY
        if targets[i] < 0:
            continue  # an infinite row: nothing descends
        row, p = field[targets[i]], pos[i]
        low = np.inf
        for a in range(4):
            m = moves[p, a]
            d = row[m] if m >= 0 else np.inf
            d_next[a] = d if d < row[p] else np.inf
            low = min(low, d_next[a])
        pick, top = 0, -1.0
        for a in range(4):
            val = draws[i, a] if d_next[a] == low else 0.0
            if val > top:
                pick, top = a, val
        if np.isfinite(d_next[pick]):
            acts[i] = pick


@cached_njit
def _clock() -> float:
    """``time.perf_counter()`` from compiled code."""
    with objmode(now="float64"):
        now = time.perf_counter()
    return now


@cached_njit
def _evaluate(kind, q, tables, moves, bits, xy, sign_tol, task_nodes, field, agents, rng, max_steps,
              next_hop, teammates, first_ties, no_stay, every_step, positions, actions, target_nodes):
    start = _clock()
    k, n_tasks = agents.size, task_nodes.size
    pos, remaining, task_at, targets, work_f, work_i, work_b = _start(agents, task_nodes, moves.shape[0])
    states = np.empty(k, dtype=np.int64)
    acts = np.empty(k, dtype=np.int64)
    intended, nxt, moving, static, blocked, block = _move_work(k)
    t = total_steps = n_static = n_agent = decisions = done = 0
    makespan = -1
    reassign = True
    while True:
        if reassign:
            if kind == _GREEDY:
                _nearest(xy, task_nodes, remaining, pos, targets)
            else:
                _assign(field, remaining, pos, targets, work_f, work_i, work_b)
        for i in range(k):
            positions[t, i] = pos[i]
            target_nodes[t, i] = task_nodes[targets[i]] if targets[i] >= 0 else -1
        if done == n_tasks or t >= max_steps:
            break
        if kind == _GREEDY:
            _greedy_acts(moves, xy, task_nodes, pos, targets, acts)
        elif kind == _DESCENT:
            _descent_acts(moves, field, pos, targets, rng, acts)
        else:
            _observe(moves, bits, xy, sign_tol, field, task_nodes, pos, targets, next_hop, teammates,
                     states)
            _q_acts(q, tables, states, rng, first_ties, no_stay, acts)
        for i in range(k):
            if targets[i] < 0:
                acts[i] = STAY
            else:
                decisions += 1
            actions[t, i] = acts[i]
            intended[i] = moves[pos[i], acts[i]]
        _resolve(pos, intended, nxt, moving, static, blocked, block)
        t += 1
        reassign = kind == _GREEDY or every_step
        for i in range(k):
            pos[i] = nxt[i]
            total_steps += moving[i]
            n_static += static[i]
            n_agent += blocked[i]
            hit = task_at[pos[i]]
            if hit >= 0 and remaining[hit]:
                remaining[hit] = False
                done += 1
                reassign = True
        if done == n_tasks and makespan < 0:
            makespan = t
    return t, total_steps, n_static, n_agent, makespan, decisions, _clock() - start


def evaluate(
    kind: str,
    topology: Topology,
    agents: np.ndarray,
    tasks: np.ndarray,
    rng: np.random.Generator,
    max_steps: int,
    q: np.ndarray | None = None,
    state_kind: str = "target-sign",
    sensing: str = "static",
    first_ties: bool = False,
    no_stay: bool = False,
    every_step: bool = False,
) -> tuple[dict[str, float], np.ndarray, np.ndarray, np.ndarray]:
    """One evaluation episode of the act ``kind`` (one of :data:`EVAL_KINDS`), as
    :func:`pgmarl_sumo.grid.episode.run_episode_python` runs it, draw for draw.

    ``q-table`` takes the tables ``q`` (agent i on table ``i mod len(q)``) under ``state_kind``
    and ``sensing``, with the ablation's rules: ``first_ties`` (the first best action instead of
    a random one), ``no_stay`` (never ``stay``) and ``every_step`` (the Hungarian targets
    recomputed every step, not on task completion).

    Returns the counts ``t``, ``total_steps``, ``static_collisions``, ``agent_collisions``,
    ``makespan`` (-1 unless finished), ``decisions`` and ``exec_s``: the episode's wall time
    (decisions, allocation, dynamics), clocked inside the compiled code. Outside it are the
    topology's distance table (built once per topology and closure state), the call itself
    (10–15 µs, mostly handing ``rng`` over) and, on a process's first call, compiling or loading
    the code. Then the ``positions``, ``actions`` and ``targets`` of
    :class:`~pgmarl_sumo.grid.episode.EpisodeRecord`.
    """
    tasks = np.ascontiguousarray(tasks, dtype=np.int64)
    agents = np.ascontiguousarray(agents, dtype=np.int64)
    if tasks.size == 0:
        raise ValueError("an episode needs at least one task")
    q = np.zeros((1, 1, 5)) if q is None else np.ascontiguousarray(q, dtype=np.float64)
    k = agents.size
    positions = np.empty((max_steps + 1, k), dtype=np.int64)
    targets = np.empty((max_steps + 1, k), dtype=np.int64)
    actions = np.empty((max_steps, k), dtype=np.int64)
    counts = _evaluate(
        EVAL_KINDS.index(kind), q, np.arange(k, dtype=np.int64) % len(q), topology.move_table(),
        topology.blocked_bits(), topology.xy, topology.sign_tol, tasks, distance_table(topology, tasks),
        agents, rng, max_steps, state_kind == "next-hop-sign", sensing == "static+teammates", first_ties,
        no_stay, every_step, positions, actions, targets)
    t = counts[0]
    names = ("t", "total_steps", "static_collisions", "agent_collisions", "makespan", "decisions", "exec_s")
    return dict(zip(names, counts, strict=True)), positions[:t + 1], actions[:t], targets[:t + 1]
