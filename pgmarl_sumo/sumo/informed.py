"""``vrp`` told more than the platform knows: the episode's future requests, or where requests came from.

``vrp-oracle`` plans every request of the episode from the start, each with its release as the
earliest start of its service: a vehicle whose first planned request is not released yet drives to
the edge before it and waits there; it is given the request only at its release (the perfect-
information bound of a run with arrivals). ``vrp-centroids`` is ``vrp`` over the known tasks whose
vehicles without a task wait at the k-means centres (k = fleet size) of the training episodes'
requests (:mod:`pgmarl_sumo.sumo.history`), one vehicle per centre, matched by route cost: a hand rule
that uses history. Neither learns anything.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from pgmarl_sumo.sumo.history import centroids, task_xy
from pgmarl_sumo.sumo.state import FleetState, TaskStatus
from pgmarl_sumo.sumo.tasks import usable_arcs
from pgmarl_sumo.sumo.vrp import PostedVrpController, VrpController


class VrpOracleController(VrpController):
    """``vrp-oracle``: ``vrp`` over every request of the episode, released or not."""

    name = "vrp-oracle"

    def prepare(self, state: FleetState) -> None:
        super().prepare(state)
        self._released = -1
        """Tasks released when the plan was made: it is solved again at each release, as ``vrp``'s is."""

    def planned_tasks(self, state: FleetState) -> np.ndarray:
        return np.flatnonzero(state.status != TaskStatus.DONE)

    def assign(self, state: FleetState, free: np.ndarray) -> Iterator[tuple[int, int]]:
        released = int((state.status != TaskStatus.FUTURE).sum())
        if released != self._released:
            self._facts, self._released = None, released
        yield from super().assign(state, free)


class VrpCentroidsController(PostedVrpController):
    """``vrp-centroids``: ``vrp``; a vehicle without a task waits at a centre of past requests."""

    name = "vrp-centroids"
    uses_history = True

    def learn(self) -> None:
        job, topo = self.job, self.topology
        self.centres = centroids(task_xy(topo, job.history), len(job.depots), job.seed) \
            if job.history else np.zeros((0, 2))
        """The k-means centres of the history's requests."""
        arcs = usable_arcs(self.network)
        mid = (topo.xy[topo.arc_src[arcs]] + topo.xy[topo.arc_dst[arcs]]) / 2
        self.centre_arcs = np.array([arcs[np.argmin(np.linalg.norm(mid - c, axis=1))] for c in self.centres],
                                    dtype=np.int64)
        """The usable arc whose midpoint is nearest each centre: where a vehicle waits for it."""

    def post_arcs(self, state: FleetState) -> np.ndarray:
        return self.centre_arcs
