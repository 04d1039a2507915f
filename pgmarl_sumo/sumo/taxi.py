"""``sumo-taxi``: SUMO's own ``device.taxi`` dispatch serving the tasks (an external peer).

Each task becomes a one-person ride from the task edge (at its position) to
the first connected open edge after it, requested at its release (or when its
edge reopens, as SUMO refuses a reservation on a closed edge); the fleet are
taxis (``--device.taxi.explicit``) with capacity 1, the inspection time as
pick-up duration (one value for the fleet: the longest ``service_s``) and no
drop-off time. A task is done when its rider has boarded and the pick-up
duration has passed (its service starts at boarding). SUMO routes the taxis
itself, around closures; a taxi SUMO reports empty is idle.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.sumo.episode import Episode
from pgmarl_sumo.sumo.job import taxi_args
from pgmarl_sumo.sumo.state import TaskStatus


class TaxiEpisode(Episode):
    """The fleet as SUMO taxis; tasks as ride requests."""

    person_capacity = 1

    def sumo_args(self) -> list[str]:
        return [*super().sumo_args(), *taxi_args(self.job, self.state.vehicles)]

    @property
    def service_s(self) -> float:
        return max(t.service_s for t in self.job.tasks)

    def type_params(self) -> dict[str, str]:
        return {"device.taxi.pickUpDuration": str(self.service_s), "device.taxi.dropOffDuration": "0"}

    def setup(self) -> None:
        self.persons = [f"task_{t.task_id}" for t in self.job.tasks]
        self.person_index = {p: k for k, p in enumerate(self.persons)}
        self.boarded = np.full(len(self.persons), np.nan)
        self.requested = np.zeros(len(self.persons), dtype=bool)
        self.request_open_tasks()

    def request_open_tasks(self) -> None:
        """Book a ride for every released task whose edge is open (SUMO refuses closed origins)."""
        st, topo = self.state, self.closures.truth.topology  # SUMO's taxis see the closures as they are
        released = st.status != TaskStatus.FUTURE
        for k in np.flatnonzero(~self.requested & released & ~topo.closed[st.task_arc]):
            task, arc = self.job.tasks[k], int(st.task_arc[k])
            after = [a for a in self.network.next_arcs(arc) if not topo.closed[a]]
            self.sim.add_ride(self.persons[k], task.edge, task.pos, topo.arc_ids[after[0] if after else arc])
            self.requested[k] = True

    def control(self, t: float, entered: list[int], finished: list[int]) -> None:
        """Book rides as task edges open; boarding marks the service; SUMO does the dispatch."""
        st = self.state
        if not self.requested.all():
            self.request_open_tasks()
        for pid, veh in self.sim.riders().items():  # each booked person, "" until it boards
            k = self.person_index[pid]
            if veh and np.isnan(self.boarded[k]):
                self.boarded[k] = st.service_start[k] = t
                st.task_vehicle[k] = st.index.get(veh, -1)
                st.status[k] = TaskStatus.ASSIGNED
        done = (st.status == TaskStatus.ASSIGNED) & (t >= self.boarded + self.service_s)
        st.status[done] = TaskStatus.DONE
        st.done_at[done] = self.boarded[done] + self.service_s
        self.recorder.decisions = int(np.isfinite(self.boarded).sum())

    def idle_vehicles(self) -> int:
        return self.sim.idle_taxis()
