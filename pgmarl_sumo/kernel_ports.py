"""Compiled ports of the library routines training relies on, exact to their results.

Each reproduces the library's arithmetic and, for the random one, its draws
from the generator, so the compiled kernel (:mod:`pgmarl_sumo.kernel`) can
match the pure-Python path bit for bit:

- :func:`pairwise_sum`: ``ndarray.sum()`` of float64 (numpy's pairwise summation);
- :func:`linear_sum_assignment`: scipy's shortest augmenting path solver
  (Crouse's algorithm, with its tie rules), for matrices with no more rows than columns;
- :func:`choice`: ``Generator.choice(pop, size, replace=False)`` (Floyd's sampling
  and the shuffle numpy applies).

``tests/test_kernel.py`` compares each with the library it ports.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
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


@njit(cache=True)
def pairwise_sum(a: np.ndarray) -> float:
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


@njit(cache=True)
def linear_sum_assignment(c, col4row, u, v, spc, path, row4col, sr, sc, remaining) -> None:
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


@njit(cache=True)
def choice(rng, pop, idx, hash_set) -> None:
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
