"""A value of a vehicle's place and time V(junction, time bin), learned by TD(0) from the training
episodes' requests, and the three rows that use it.

V is learned in the graph world, not in SUMO: per training episode (:mod:`pgmarl_sumo.sumo.history`)
and bin b of :data:`BIN_S` seconds, a vehicle waiting at junction j earns r(j, b) = Σ exp(−t(j, k) /
:data:`TAU_S`) over the requests k released in the bin, t the free-flow time from j to the request's
point; V(j, b) = r(j, b) + γ V(j, b + 1) by TD(0) sweeps over the episodes (V is 0 after the last bin).
It transfers to the test episodes because they share the network and the arrival process; only the
draws differ. The rows, all ``vrp`` with its legs driven as ``vrp`` drives them:

- ``vrp-value-sN``: a vehicle without a task waits at a post, the posts of a bin the spaced peaks of
  V(·, b), one vehicle per post matched by route cost (as ``vrp-centroids`` sends them);
- ``vrp-value-weighted-sN`` (the learned row): those posts, and a plan that pays ``value_weight_s``
  seconds of completion per unit of V it gives up where it leaves each vehicle;
- ``vrp-potential-sN``: that plan, and V as the potential of the PG-MARL executor's idle moves: a
  vehicle without a task climbs V(·, b) junction by junction to a local peak.

N is the training seed. ``docs/strategies.md`` states the rules and how the constants were set.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.state import FleetState
from pgmarl_sumo.sumo.tasks import Task, usable_arcs
from pgmarl_sumo.sumo.vrp import PostedVrpController

#: width of a time bin (s)
BIN_S = 300.0
#: TD(0) step size
ALPHA = 0.1
#: discount per bin
GAMMA = 0.9
#: TD(0) sweeps over the training episodes
SWEEPS = 30
#: the kernel's time scale (s): a request this far in free-flow time counts exp(-1)
TAU_S = 20.0
#: posts are farther apart than this many kernel time scales of free-flow driving (at the network's
#: length-weighted mean speed limit), so that no two posts cover the same requests
SPACING_TAU = 2.0
#: post spacing where no distance is given (m)
PEAK_RADIUS_M = 300.0
#: posts only where V exceeds this (expected requests)
MIN_VALUE = 0.05
#: speed of an edge with no known limit (m/s)
DEFAULT_SPEED_MPS = 13.89


def split_episodes(history: tuple[Task, ...]) -> list[tuple[Task, ...]]:
    """The history's requests per training episode: an episode ends where a task id comes again (the
    drawn ids start at ``t0`` in every episode; a tasks file repeats its own)."""
    out: list[list[Task]] = []
    seen: set[str] = set()
    for task in history:
        if not out or task.task_id in seen:
            out.append([])
            seen = set()
        out[-1].append(task)
        seen.add(task.task_id)
    return [tuple(e) for e in out]


def free_flow_times(topology: Topology, arcs: np.ndarray, speed: np.ndarray,
                    tasks: tuple[Task, ...]) -> np.ndarray:
    """``(junctions, tasks)`` free-flow seconds from each junction to each task's point, over ``arcs``."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    n = topology.n_nodes
    step = topology.arc_length[arcs] / speed[arcs]
    order = np.lexsort((step, topology.arc_src[arcs], topology.arc_dst[arcs]))  # the fastest of parallel arcs
    dst, src, step = topology.arc_dst[arcs][order], topology.arc_src[arcs][order], step[order]
    first = np.ones(step.size, dtype=bool)
    first[1:] = (dst[1:] != dst[:-1]) | (src[1:] != src[:-1])
    graph = csr_matrix((step[first], (dst[first], src[first])), shape=(n, n))  # reversed: to the sources
    index = np.array([topology.arc_index(t.edge) for t in tasks], dtype=np.int64)
    src, inverse = np.unique(topology.arc_src[index], return_inverse=True)
    to_src = dijkstra(graph, indices=src).T  # (junctions, sources): from each junction to each source
    along = np.array([t.pos for t in tasks]) / speed[index]
    return to_src[:, inverse] + along[None, :]


def rewards(times: np.ndarray, release_s: np.ndarray, n_bins: int, tau_s: float = TAU_S) -> np.ndarray:
    """``(junctions, n_bins)`` r(j, b) of one episode: the kernel summed over the requests of each bin."""
    kernel = np.exp(-times / tau_s)  # an unreachable request (inf) counts 0
    out = np.zeros((times.shape[0], n_bins))
    bins = np.minimum((release_s // BIN_S).astype(np.int64), n_bins - 1)
    for b in np.unique(bins):
        out[:, b] = kernel[:, bins == b].sum(axis=1)
    return out


def td_value(episode_rewards: list[np.ndarray], rng: np.random.Generator, alpha: float = ALPHA,
             gamma: float = GAMMA, sweeps: int = SWEEPS) -> np.ndarray:
    """``(junctions, bins + 1)`` V learned by TD(0): for each episode (in a seeded order each sweep) and
    bin b, V(·, b) += α (r(·, b) + γ V(·, b + 1) − V(·, b)); the last column is the terminal 0."""
    n_nodes, n_bins = episode_rewards[0].shape
    value = np.zeros((n_nodes, n_bins + 1))
    for _ in range(sweeps):
        for e in rng.permutation(len(episode_rewards)).tolist():
            r = episode_rewards[e]
            for b in range(n_bins):
                value[:, b] += alpha * (r[:, b] + gamma * value[:, b + 1] - value[:, b])
    return value


def peaks(value: np.ndarray, xy: np.ndarray, candidates: np.ndarray, count: int,
          radius_m: float = PEAK_RADIUS_M) -> np.ndarray:
    """Up to ``count`` of the ``candidates`` (junctions), best-valued first, each farther than
    ``radius_m`` from every one before it (greedy non-maximum suppression; ties to the lower index)."""
    order = candidates[np.argsort(-value[candidates], kind="stable")]
    kept: list[int] = []
    for j in order.tolist():
        if len(kept) == count:
            break
        if all(np.hypot(*(xy[j] - xy[k])) > radius_m for k in kept):
            kept.append(j)
    return np.array(kept, dtype=np.int64)


class VrpValueController(PostedVrpController):
    """``vrp-value-sN``: ``vrp``; a vehicle without a task waits at a peak of the learned V(·, bin)."""

    name = "vrp-value"
    uses_history = True
    #: the training seed of its history (None: the run's seed)
    training_seed: int | None = None

    def learn(self) -> None:
        job, topo = self.job, self.topology
        arcs = usable_arcs(self.network)
        limits = self.network.speed_limit
        speed = np.where(np.isfinite(limits) & (limits > 0), limits, DEFAULT_SPEED_MPS) \
            if limits is not None else np.full(topo.n_arcs, DEFAULT_SPEED_MPS)
        n_bins = max(1, int(np.ceil(job.horizon_s / BIN_S)))
        mean_speed = float((topo.arc_length[arcs] * speed[arcs]).sum() / topo.arc_length[arcs].sum())
        self.spacing_m = SPACING_TAU * TAU_S * mean_speed
        """Least distance between two posts (m)."""
        episodes = split_episodes(job.history)
        if episodes:
            learned = [rewards(free_flow_times(topo, arcs, speed, e), np.array([t.release_s for t in e]),
                               n_bins) for e in episodes]
            seed = job.seed if self.training_seed is None else self.training_seed
            self.value = td_value(learned, np.random.default_rng(seed))
        else:
            self.value = np.zeros((topo.n_nodes, n_bins + 1))
        """V(junction, bin) learned from the history (0 without one)."""
        self.wait_arc = np.full(topo.n_nodes, -1, dtype=np.int64)
        self.wait_arc[topo.arc_dst[arcs[::-1]]] = arcs[::-1]
        """Per junction, a usable arc into it: a vehicle sent there waits at its end (-1: none)."""
        candidates = np.flatnonzero(self.wait_arc >= 0)
        self.posts_by_bin = []
        """Per bin, the junctions vehicles without a task are sent to, best first."""
        for b in range(n_bins):
            live = candidates[self.value[candidates, b] > MIN_VALUE]
            self.posts_by_bin.append(peaks(self.value[:, b], topo.xy, live, len(job.depots), self.spacing_m))

    def bin(self, state: FleetState) -> int:
        """The time bin of ``state``'s moment (the last bin from the horizon on)."""
        return min(int(state.elapsed_s // BIN_S), len(self.posts_by_bin) - 1)

    def post_arcs(self, state: FleetState) -> np.ndarray:
        return self.wait_arc[self.posts_by_bin[self.bin(state)]]


class VrpValueWeightedController(VrpValueController):
    """``vrp-value-weighted-sN``: ``vrp-value`` whose plan also pays for the value it gives up where it
    leaves each vehicle."""

    name = "vrp-value-weighted"

    def use(self, job: Job) -> None:
        super().use(job)
        self.value_weight_s = job.value_weight_s
        """Seconds of completion per unit of V given up."""

    def plan_facts(self, state: FleetState) -> object:
        return self.bin(state)  # the weights change with the bin

    def terminal(self, state: FleetState, ends: np.ndarray) -> np.ndarray:
        v = self.value[:, self.bin(state)]
        return self.value_weight_s * self.cost_per_s * (v.max() - v[self.topology.arc_dst[ends]])


class VrpPotentialController(VrpValueWeightedController):
    """``vrp-potential-sN``: the weighted plan; a vehicle without a task climbs V junction by junction."""

    name = "vrp-potential"

    def learn(self) -> None:
        super().learn()
        topo, arcs = self.topology, usable_arcs(self.network)
        by_source = arcs[np.argsort(topo.arc_src[arcs], kind="stable")]
        bounds = np.searchsorted(topo.arc_src[by_source], np.arange(topo.n_nodes + 1))
        self.out_arcs = [by_source[bounds[u]:bounds[u + 1]] for u in range(topo.n_nodes)]
        """Per junction, the usable arcs leaving it (in the order of ``usable_arcs``)."""

    def place(self, state: FleetState, idle: np.ndarray) -> dict[int, int]:
        """Each idle vehicle (in index order) climbs from the junction ahead of it to a local peak of V(·,
        this bin), passing junctions the vehicles before it wait at, and waits at the arc into it."""
        v, topo = self.value[:, self.bin(state)], self.topology
        held: set[int] = set()
        out: dict[int, int] = {}
        for w in idle.tolist():
            u, into = int(topo.arc_dst[state.arc[w]]), -1
            while True:
                steps = [a for a in self.out_arcs[u].tolist() if int(topo.arc_dst[a]) not in held]
                best = max(steps, key=lambda a: v[topo.arc_dst[a]], default=-1)
                if best < 0 or v[topo.arc_dst[best]] <= v[u]:
                    break
                u, into = int(topo.arc_dst[best]), best
            if into >= 0:
                out[w] = into
            held.add(u)
        return out


def seeded(base: type[VrpValueController], training_seed: int) -> type[VrpValueController]:
    """``<base's name>-s<seed>``: ``base`` with its V learned from training seed ``training_seed``."""
    return type(f"{base.__name__}S{training_seed}", (base,),
                {"name": f"{base.name}-s{training_seed}", "training_seed": training_seed,
                 "__doc__": f"``{base.name}`` learned from the training episodes of seed {training_seed}."})


#: the three pre-registered training seeds' rows of each use of V
VALUE_CONTROLLERS = tuple(seeded(base, s) for base in (VrpValueController, VrpValueWeightedController,
                                                       VrpPotentialController) for s in (0, 1, 2))
