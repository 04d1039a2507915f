"""Single-target cost fields on the turn graph's class graph, compiled (numba).

:func:`solve_fields` searches backwards from each target over the classes of
:class:`TurnClasses` with a bucket queue: bucket i, a stack, holds
the classes whose cost lies in ``[i w, (i + 1) w)``, ``w`` the cheapest step (so a
class is final when its bucket comes up, as in Dijkstra's search, without a heap's
comparisons); a class that a rounding lands in its own bucket again is relaxed
again, so every field is the exact fixed point. Each cost is a sum of the same
step costs in the same order as on the turn graph, so the fields are equal to
the last bit. Compiled code is cached on disk.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.sparse import csr_matrix

from pgmarl_sumo.core.jit import cached_njit


class TurnClasses:
    """The turn graph's arcs grouped by their successor sets, as the field search reads them.

    ``of[a]`` is arc a's class; class c's out-arcs are the arcs its members may enter, so
    an arc of the class graph is labelled by the turn-graph arc it enters. For the search
    backwards from a target: ``into_ptr``/``into_src``/``into_label`` list, per class d,
    the class graph's arcs into d (their source class and label); ``label_ptr``/``label_src``
    list, per turn-graph arc b, the classes that may enter b.
    """

    def __init__(self, successors: csr_matrix) -> None:
        succ = successors.tocsr().sorted_indices()
        degree = np.diff(succ.indptr)
        padded = np.full((succ.shape[0], max(int(degree.max(initial=0)), 1)), -1, dtype=np.int64)
        padded[np.repeat(np.arange(succ.shape[0]), degree), _ranks(degree)] = succ.indices
        _, first, self.of = np.unique(padded, axis=0, return_index=True, return_inverse=True)
        self.of = self.of.reshape(-1).astype(np.int64)
        src = np.repeat(np.arange(first.size), degree[first])
        rows = padded[first]
        label = rows[rows >= 0]  # each class's successors, class by class
        self.into_ptr, order = _grouped(self.of[label], first.size)
        self.into_src, self.into_label = src[order], label[order]
        self.label_ptr, order = _grouped(label, succ.shape[0])
        self.label_src = src[order]

    @property
    def n(self) -> int:
        """How many classes."""
        return self.into_ptr.size - 1


def _ranks(degree: np.ndarray) -> np.ndarray:
    """0, 1, …, d - 1 for each row's degree d, concatenated."""
    starts = np.repeat(np.cumsum(degree) - degree, degree)
    return np.arange(int(degree.sum())) - starts


def _grouped(keys: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A CSR pointer over ``n`` keys and the stable order that groups ``keys`` by it."""
    order = np.argsort(keys, kind="stable")
    return np.concatenate([[0], np.cumsum(np.bincount(keys, minlength=n))]).astype(np.int64), order


#: the most buckets: a bucket is at least the dearest step ÷ this wide
_MAX_BUCKETS = 4096
#: entries per bucket the search starts with (doubled while it needs more)
_FIRST_ENTRIES = 16
#: targets searched before their fields are copied out together (rows of the store stay in cache); blocks
#: are searched on numba's threads
_BLOCK = 16


@cached_njit
def _search(into_ptr, into_src, into_cost, label_ptr, label_src, cost, target, inv, dist, done, stack, size):
    """``dist[c]``: the cheapest cost from class c to entering arc ``target`` (inf: none). Bucket b is
    a stack, ``stack[b, :size[b]]``; ``stack`` is grown when a bucket is full (and returned), and every
    bucket is left empty."""
    dist[:] = np.inf
    done[:] = -1.0
    first, mask = cost[target], stack.shape[0] - 1
    if not np.isfinite(first):
        return stack
    seeds = label_src[label_ptr[target]:label_ptr[target + 1]]  # the classes that enter the target
    while stack.shape[1] < seeds.size:
        stack = _widened(stack)
    i = int(first * inv)
    dist[seeds] = first
    stack[i & mask, :seeds.size] = seeds  # every bucket is empty when a search starts
    size[i & mask] = live = seeds.size
    while live > 0:
        b = i & mask
        while size[b] > 0:
            size[b] -= 1
            c = stack[b, size[b]]
            live -= 1
            d = dist[c]
            if d == done[c] or int(d * inv) != i:
                continue  # relaxed at this cost already, or an entry left behind by a cheaper one
            done[c] = d
            for k in range(into_ptr[c], into_ptr[c + 1]):
                nd = d + into_cost[k]  # inf through a closed arc: never taken
                p = into_src[k]
                if nd < dist[p]:
                    dist[p] = nd
                    pb = int(nd * inv) & mask
                    if size[pb] == stack.shape[1]:
                        stack = _widened(stack)
                    stack[pb, size[pb]] = p
                    size[pb] += 1
                    live += 1
        i += 1
    return stack


@cached_njit
def _widened(stack):
    """``stack`` with room for twice the entries per bucket."""
    out = np.empty((stack.shape[0], 2 * stack.shape[1]), dtype=stack.dtype)
    out[:, :stack.shape[1]] = stack
    return out


@cached_njit
def _buckets(into_cost):
    """``(1 / width, count)`` of the search's buckets for these step costs."""
    width, top = np.inf, 0.0
    for w in into_cost:
        if 0.0 < w < width:
            width = w
        if np.isfinite(w) and w > top:
            top = w
    width = 1.0 if not np.isfinite(width) else max(width, top / _MAX_BUCKETS)
    count = 1
    while count < int(top / width) + 2:  # every open cost lies within this many buckets of the current
        count *= 2
    return 1.0 / width, count


@cached_njit
def _block(into_ptr, into_src, into_cost, label_ptr, label_src, of, cost, targets, out, col, inv, buckets):
    """Search ``targets`` (at most :data:`_BLOCK`) with scratch of its own, then copy their fields out
    together into columns ``col, col + 1, …`` of ``out`` (its rows stay in cache)."""
    m, n = targets.size, into_ptr.size - 1
    dist, done = np.empty((m, n)), np.empty(n)
    stack = np.empty((buckets, _FIRST_ENTRIES), dtype=np.int64)  # grown on demand: every search does
    size = np.zeros(buckets, dtype=np.int64)
    for i in range(m):
        stack = _search(into_ptr, into_src, into_cost, label_ptr, label_src, cost, targets[i], inv, dist[i],
                        done, stack, size)
    for a in range(of.size):
        for i in range(m):
            out[a, col + i] = dist[i, of[a]]
    for i in range(m):
        out[targets[i], col + i] = 0.0


@cached_njit(parallel=True)
def _solve(into_ptr, into_src, into_label, label_ptr, label_src, of, cost, targets, out, first_col):
    into_cost = cost[into_label]
    inv, buckets = _buckets(into_cost)
    blocks = (targets.size + _BLOCK - 1) // _BLOCK
    if blocks == 1:  # one block: no threads to start
        _block(into_ptr, into_src, into_cost, label_ptr, label_src, of, cost, targets, out, first_col, inv,
               buckets)
        return
    for b in numba.prange(blocks):  # blocks write disjoint columns: the fields do not depend on threads
        j0 = b * _BLOCK
        j1 = min(j0 + _BLOCK, targets.size)
        _block(into_ptr, into_src, into_cost, label_ptr, label_src, of, cost, targets[j0:j1], out,
               first_col + j0, inv, buckets)


@cached_njit
def gather(store, rows, cols):
    """``store[rows][:, cols]`` in one pass (no copy of whole rows first)."""
    out = np.empty((rows.size, cols.size))
    for i in range(rows.size):
        r = rows[i]
        for j in range(cols.size):
            out[i, j] = store[r, cols[j]]
    return out


def load() -> None:
    """Load the search and :func:`gather` for the router's argument types (compiling them on a
    machine's first run), so that the first field of an episode is not charged the load."""
    index, value = np.zeros(1, dtype=np.int64), np.zeros(1)
    _solve.compile((*(numba.typeof(index),) * 6, numba.typeof(value), numba.typeof(index),
                    numba.typeof(np.zeros((1, 1))), numba.int64))
    gather.compile((numba.typeof(np.zeros((1, 1))), numba.typeof(index), numba.typeof(index)))


def solve_fields(classes: TurnClasses, cost: np.ndarray, targets: np.ndarray, out: np.ndarray,
                 first_col: int) -> None:
    """Write into column ``first_col + j`` of ``out`` (``(arcs, columns)``, C-contiguous: the router's
    store) the cheapest cost from each arc to being on ``targets[j]`` (0 on it).

    ``cost[b]`` is what entering arc b costs, inf where b is closed; it must not be negative.
    """
    _solve(classes.into_ptr, classes.into_src, classes.into_label, classes.label_ptr, classes.label_src,
           classes.of, np.asarray(cost, dtype=np.float64), np.asarray(targets, dtype=np.int64), out,
           first_col)
