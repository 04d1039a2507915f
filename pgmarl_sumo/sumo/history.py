"""The request history of training episodes, and the places it says requests come from.

Training episodes are drawn exactly as a run's test episodes are (:func:`pgmarl_sumo.sumo.config.
plan_episodes`), from a subtree of the seed's generator no test episode lies in: children of
``SeedSequence(seed, spawn_key=(HISTORY_KEY,))``, where test episode e is child e of
``SeedSequence(seed)``. A strategy that uses history therefore never sees a request it is tested on.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.sumo.tasks import Task

#: the spawn key of the training subtree (test episodes are children 0 … E-1 of the seed itself)
HISTORY_KEY = 1_000_000
#: training episodes a history holds
HISTORY_EPISODES = 50


def history_seeds(seed: int) -> np.random.SeedSequence:
    """The generator whose children are the training episodes of ``seed``."""
    return np.random.SeedSequence(seed, spawn_key=(HISTORY_KEY,))


def task_xy(topology: Topology, tasks: tuple[Task, ...]) -> np.ndarray:
    """``(tasks, 2)`` each task's point: along its edge's chord at its position's fraction."""
    arcs = np.array([topology.arc_index(t.edge) for t in tasks], dtype=np.int64)
    frac = np.array([t.pos for t in tasks]) / np.maximum(topology.arc_length[arcs], 1e-9)
    src, dst = topology.xy[topology.arc_src[arcs]], topology.xy[topology.arc_dst[arcs]]
    return src + np.clip(frac, 0.0, 1.0)[:, None] * (dst - src)


def centroids(points: np.ndarray, k: int, seed: int) -> np.ndarray:
    """``(k, 2)`` k-means centres of ``points`` (k-means++ start, seeded; fewer if fewer points)."""
    k = min(k, len(points))
    if k == 0:
        return np.zeros((0, 2))
    from scipy.cluster.vq import kmeans2  # here: the CLI's help imports this module

    centres, _ = kmeans2(np.asarray(points, dtype=float), k, minit="++", seed=np.random.default_rng(seed))
    return centres
