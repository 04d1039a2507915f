"""``vrp-sampled``: ``vrp`` that plans, besides the tasks it knows, requests it samples from the true
arrival process.

At each solve the requests not yet released (the episode's count less those released) are drawn as
phantoms from the scenario's true process: release times by the Poisson rate from now (the process
is memoryless), places by the same hot spots and the same rule as the requests themselves
(:func:`pgmarl_sumo.sumo.arrivals.draw_places`), from the row's own generator (seeded with the
episode's seed and :data:`SAMPLE_KEY`, never the episode's draws). The plan covers tasks and phantoms;
a vehicle is given only the real, released tasks of its plan, and once it has none it waits on the
way to the first phantom of its plan. It is told the distribution of the requests, not the requests:
not an oracle under the pre-registration (``docs/results/learning.md``), and it learns nothing.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.sumo.arrivals import Arrivals, Hotspots, draw_places
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.state import FleetState, TaskStatus
from pgmarl_sumo.sumo.vrp import VrpController

#: mixed into the episode's seed for the row's own generator
SAMPLE_KEY = 2_000_000


class VrpSampledController(VrpController):
    """``vrp-sampled``: ``vrp`` over the known tasks and phantoms sampled from the true process."""

    name = "vrp-sampled"
    uses_process = True

    def use(self, job: Job) -> None:
        super().use(job)
        self.arrivals = Arrivals.parse(job.arrivals)
        self.hotspots = Hotspots.parse(job.hotspots)
        self.rng = np.random.default_rng([job.seed, SAMPLE_KEY])
        """The row's own generator of phantoms."""
        self.service_s = float(job.tasks[0].service_s) if job.tasks else 0.0

    def phantoms(self, state: FleetState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        count = int((state.status == TaskStatus.FUTURE).sum())
        if self.arrivals is None or count == 0:
            return super().phantoms(state)
        release = state.elapsed_s + self.arrivals.release_times(count, self.rng)
        arcs, frac = draw_places(self.network, count, self.hotspots, self.rng)
        return (arcs, frac * self.topology.arc_length[arcs], np.full(count, self.service_s),
                release.astype(float))

    def station(self, state: FleetState, v: int) -> int:
        """A vehicle waiting for a planned task waits as ``vrp``'s; one without a task on the way to the
        first phantom of its plan (at the end of the edge before it)."""
        if v in self.waits_for or v not in self.phantom_posts:
            return super().station(state, v)
        route = self.router.route(int(state.arc[v]), self.phantom_posts[v])
        return route[-2] if route is not None and len(route) >= 2 else -1
