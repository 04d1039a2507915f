"""``vrp`` told more than the platform knows: the episode's future requests.

``vrp-oracle`` plans every request of the episode from the start, each with its release as the
earliest start of its service: a vehicle whose first planned request is not released yet drives to
the edge before it and waits there; it is given the request only at its release (the perfect-
information bound of a run with arrivals). It learns nothing.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from pgmarl_sumo.sumo.state import FleetState, TaskStatus
from pgmarl_sumo.sumo.vrp import VrpController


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
