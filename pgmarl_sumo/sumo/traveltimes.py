"""Live edge travel times from SUMO for the ``traveltime`` routing weight.

Every :data:`SAMPLE_S` simulated seconds the mean speed of the vehicles on
each fleet edge in the last step is read (one ``edge.getLastStepMeanSpeed``
call per edge; SUMO gives the speed limit where no vehicle was, so an empty
edge costs its free-flow time); every :data:`PERIOD_S` seconds the router's
step costs become the mean travel time, length over speed, of the samples
since the last update (it then drops its cached fields). A periodic batch
read rather than edge subscriptions: a subscription is served every step for
every edge, while the costs change only once a period, and libsumo's calls
are in-process function calls (about a microsecond each), so a read of
thousands of edges every few seconds costs little next to the steps.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.sim import Simulator

#: edge speeds are read this often (simulated s)
SAMPLE_S = 10.0
#: the router's step costs are set this often (simulated s), to the mean of the samples since the last time
PERIOD_S = 60.0
#: an edge of standing traffic costs its length over this speed (m/s), not an infinite time
MIN_SPEED_MPS = 0.5


class LiveTravelTimes:
    """Feeds a ``traveltime`` router with the travel times SUMO's traffic gives."""

    def __init__(self, sim: Simulator, router: TurnRouter) -> None:
        self.sim = sim
        self.router = router
        topo = router.network.topology
        self.edges = topo.arc_ids
        self.length = topo.arc_length
        self._sum = np.zeros(topo.n_arcs)
        self._samples = 0
        self._next_sample = -np.inf
        self._next_update = -np.inf
        self.updates = 0
        """Times the router's step costs were set."""

    def on_step(self, t: float) -> None:
        """Sample when a sample is due at t, and set the router's costs when an update is."""
        if t < self._next_sample:
            return
        self._next_sample = t + SAMPLE_S
        speed = np.maximum(np.asarray(self.sim.edge_speeds(self.edges), dtype=np.float64), MIN_SPEED_MPS)
        self._sum += self.length / speed
        self._samples += 1
        if t >= self._next_update:
            self._next_update = t + PERIOD_S
            self.router.set_step_cost(self._sum / self._samples)
            self._sum[:] = 0.0
            self._samples = 0
            self.updates += 1
