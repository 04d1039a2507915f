"""``sumo-taxi``: SUMO's own ``device.taxi`` dispatch serving the tasks (an external peer).

Each task becomes a one-person ride from the task edge (at its position) to
the first connected open edge after it, requested at t = 0 (or when its edge
reopens, as SUMO refuses a reservation on a closed edge); the fleet are
taxis (``--device.taxi.explicit``) with capacity 1, the inspection time as
pick-up duration (one value for the fleet: the longest ``service_s``) and no
drop-off time. A task is done when its rider has boarded and the pick-up
duration has passed. SUMO routes the taxis itself, around closures.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.sumo.episode import FleetEpisode

DISPATCH_PERIOD_S = 5


class TaxiEpisode(FleetEpisode):
    """The fleet as SUMO taxis; tasks as ride requests."""

    person_capacity = 1

    def make_controller(self) -> None:
        return None

    def command(self, binary: str) -> list[str]:
        fleet = ",".join(self.vehicles)
        return [*super().command(binary), "--device.taxi.explicit", fleet,
                "--device.taxi.vclasses", self.job.vclass,
                "--device.taxi.dispatch-algorithm", self.job.taxi_dispatch,
                "--device.taxi.dispatch-period", str(DISPATCH_PERIOD_S),
                "--device.taxi.idle-algorithm", "stop"]

    def create_type(self) -> None:
        super().create_type()
        self.service = max(t.service_s for t in self.job.tasks)
        self.sim.vehicletype.setParameter(self.fleet_type, "device.taxi.pickUpDuration", str(self.service))
        self.sim.vehicletype.setParameter(self.fleet_type, "device.taxi.dropOffDuration", "0")

    def setup_fleet(self) -> None:
        super().setup_fleet()
        self.persons = [f"task_{t.task_id}" for t in self.job.tasks]
        self.boarded = np.full(len(self.persons), np.nan)
        self.requested = np.zeros(len(self.persons), dtype=bool)
        self.request_open_tasks()

    def request_open_tasks(self) -> None:
        """Book a ride for every task whose edge is open (SUMO refuses closed origins)."""
        sim = self.sim
        for k in np.flatnonzero(~self.requested & ~self.topology.closed[self.task_arc]):
            pid, task, arc = self.persons[k], self.job.tasks[k], int(self.task_arc[k])
            after = [a for a in self.network.next_arcs(arc) if not self.topology.closed[a]]
            sim.person.add(pid, task.edge, task.pos, depart=self.time)
            dest = self.topology.arc_ids[after[0] if after else arc]
            sim.person.appendDrivingStage(pid, dest, lines="taxi")
            sim.person.subscribe(pid, [self.tc.VAR_VEHICLE])
            self.requested[k] = True

    def control(self, t: float, entered: list[int], finished: list[int]) -> None:
        """Book rides as task edges open; boarding marks the service; SUMO does the dispatch."""
        if not self.requested.all():
            self.request_open_tasks()
        subs = self.sim.person.getAllSubscriptionResults()
        for k, pid in enumerate(self.persons):
            veh = subs.get(pid, {}).get(self.tc.VAR_VEHICLE, "")
            if veh and np.isnan(self.boarded[k]):
                self.boarded[k] = t
                self.task_vehicle[k] = self.index.get(veh, -1)
                self.task_state[k] = 1
            if self.task_state[k] == 1 and t >= self.boarded[k] + self.service:
                self.task_state[k] = 2
                self.done_at[k] = self.boarded[k] + self.service
        self.decisions = int(np.isfinite(self.boarded).sum())
