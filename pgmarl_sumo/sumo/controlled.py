"""The fleet driven by one of our controllers, their decisions applied through the simulator.

A service is a stop of ``service_s`` on the task edge at ``pos``, off the
lane (a parking stop) so it blocks nobody; a vehicle without a task parks on
its edge until it gets one (or at the end of the edge its controller names:
:meth:`~pgmarl_sumo.sumo.controllers.Controller.station`); a vehicle that stands still on its way for
``stall_s`` gives its task back (:meth:`ControlledEpisode.watch_stall`).
Dispatch runs once the whole fleet is on the road, whenever a service ends, a
task is given back or a new one arrives, and after a closure change the
platform learns of.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.core.policy_file import load_policy
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.controllers import Controller
from pgmarl_sumo.sumo.decisions import Assign, Decision, Hop, Park, Route
from pgmarl_sumo.sumo.episode import Episode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.sim import Simulator
from pgmarl_sumo.sumo.strategies import make_controller

#: a parking stop lasts "forever" (until the vehicle is dispatched)
PARK_S = 1e7
#: below this speed (m/s) a vehicle counts as standing still
STILL_MPS = 0.1


class ControlledEpisode(Episode):
    """The fleet driven by one of our controllers; their decisions applied through the simulator."""

    def __init__(self, job: Job, sim: Simulator | None = None, network: SumoNetwork | None = None) -> None:
        super().__init__(job, sim, network)
        self.controller = self.make_controller(job)
        self.controller.truth = self.closures.truth.topology
        self.controller.use(job)
        self.dispatched = False
        self.released = False
        """A task was released since the last dispatch (its vehicle was lost or missed its stop, or SUMO
        refused the route to it)."""
        self.stations = np.full(self.state.n, -1, dtype=np.int64)
        """Per vehicle, the arc at whose end it is parked or heading to park (-1: none)."""

    def make_controller(self, job: Job) -> Controller:
        """The job's strategy, driving with its policy file if it has one."""
        policy = load_policy(job.policy_file)[0] if job.policy_file else None
        return make_controller(job.strategy, self.network, self.router, policy,
                               np.random.default_rng(job.seed), job.commit)

    def setup(self) -> None:
        self.controller.prepare(self.state)

    def run(self) -> dict:
        """The episode's record with the controller's planner figures (``replans``, …)."""
        return {**super().run(), **self.controller.stats()}

    def control(self, t: float, entered: list[int], finished: list[int]) -> None:
        """Finish services, dispatch (first once the whole fleet is on the road), steer."""
        st = self.state
        for v in finished:
            st.finish(v, t)
        if not self.dispatched:
            if not (st.on_road | st.lost).all():
                return
            self.dispatched = True
            self.dispatch()
        elif finished or self.released:
            self.dispatch()
        if entered:
            self.apply(self.controller.on_enter(st, entered))

    def on_closure(self) -> None:
        if self.dispatched and self.controller.sees_closures:
            self.apply(self.controller.on_closure(self.state))
            self.dispatch()

    def on_arrival(self, tasks) -> None:
        """New tasks are open: dispatch (once the first dispatch has run)."""
        if self.dispatched:
            self.dispatch()

    def on_sighted(self, vehicles: list[int]) -> None:
        if self.dispatched:
            self.apply(self.controller.resee(self.state, vehicles))

    def dispatch(self) -> None:
        """Give free vehicles targets; start each newly targeted vehicle, park those without."""
        st = self.state
        self.released = False
        free = st.candidates()
        if free.size == 0:
            return
        for v, k in self.controller.assign(st, free):
            if k < 0:
                st.target[v] = -1
                self.park(v, self.controller.station(st, v))
            elif k != st.target[v] or st.parked[v]:
                self.assign(v, k)
                self.unpark(v)
                self.apply(self.controller.start(st, v))

    def assign(self, v: int, k: int) -> None:
        """Vehicle v heads for task k; under dispatch commitment it keeps it from now on."""
        self.state.target[v] = k
        if k >= 0 and self.job.commit == "dispatch":
            self.state.commit(v)

    # --- applying decisions -----------------------------------------------------------------
    def apply(self, decisions) -> None:
        for d in decisions:
            self.recorder.decisions += d.choices
            self.apply_one(d)

    def apply_one(self, d: Decision) -> None:
        st, v = self.state, d.vehicle
        if isinstance(d, Assign):
            if d.task != st.target[v]:
                self.assign(v, d.task)
        elif isinstance(d, Park):
            self.release(v)
            self.park(v)
        elif isinstance(d, Route):
            if d.replace:
                k = st.target[v]
                self.release(v)
                self.assign(v, k)
                self.closures.reroutes += 1
            for route in d.options:
                if (self.set_route(v, route) or d.serve) and (not d.serve or self.serve(v)):
                    return
            st.target[v] = -1
            self.park(v)
            # SUMO refused a route there is (mid-junction): dispatch again next step, or a fleet with
            # no event ahead would leave the task open to the horizon
            self.released |= bool(d.options)
        elif isinstance(d, Hop):
            if st.stop_set[v] and st.task_arc[st.target[v]] not in d.route:
                self.drop_stop(v)  # a new way that leaves out the task edge (it closed ahead)
            if self.set_route(v, d.route) and d.route[-1] == st.task_arc[st.target[v]] and not self.serve(v):
                self.set_route(v, d.detour)

    def set_route(self, v: int, arcs: tuple[int, ...]) -> bool:
        """Replace vehicle v's route; a refusal (e.g. mid-junction) is counted. SUMO is always asked,
        even for the edges v's route already holds: a scenario's rerouter may have changed it since."""
        if self.sim.set_route(self.state.vehicles[v], [self.topology.arc_ids[a] for a in arcs]):
            self.state.set_route(v, arcs)
            return True
        self.recorder.command_errors += 1
        return False

    def stop_lane(self, edge: str) -> int:
        """Index of the first fleet lane of ``edge`` that no closure holds now."""
        closed = self.closures.closed_targets
        lanes = [lane for lane in self.network.lanes[edge] if lane not in closed] or self.network.lanes[edge]
        return int(lanes[0].rsplit("_", 1)[1])

    def serve(self, v: int) -> bool:
        """Set the service stop of v's target (its route must reach the task point)."""
        task = self.job.tasks[self.state.target[v]]
        if not self.sim.set_stop(self.state.vehicles[v], task.edge, task.pos, self.stop_lane(task.edge),
                                 task.service_s, park=True):
            return False
        self.state.set_stop(v)
        return True

    def drop_stop(self, v: int) -> None:
        """Cancel vehicle v's service stop; it keeps its task."""
        if not self.sim.cancel_next_stop(self.state.vehicles[v]):
            self.recorder.command_errors += 1
        self.state.drop_stop(v)

    def release(self, v: int) -> None:
        """Drop vehicle v's target (and its service stop if one was set)."""
        if self.state.stop_set[v]:
            self.sim.cancel_next_stop(self.state.vehicles[v])
        self.state.release(v)

    def park(self, v: int, station: int = -1) -> None:
        """Park vehicle v at the end of ``station`` (an arc it drives to), else of its current edge or the
        next one, until it gets a task."""
        st = self.state
        if st.lost[v] or (station >= 0 and self.head_for(v, station)) or st.parked[v]:
            return
        vid, topo = st.vehicles[v], self.topology
        edges, here = self.sim.route(vid)
        route = [topo.arc_index(e) for e in edges[here:]]
        if len(route) == 1:
            nxt = self.network.next_arcs(route[0])
            open_ = [a for a in nxt if not self.closures.truth.topology.closed[a]] or list(nxt)
            if open_:
                self.set_route(v, (*route, int(open_[0])))
                route.append(int(open_[0]))
        for a in route[:2]:
            edge = topo.arc_ids[a]
            if self.sim.set_stop(vid, edge, max(topo.arc_length[a] - 1.0, 0.1), self.stop_lane(edge), PARK_S,
                                 park=True):
                st.parked[v] = True
                return
        self.recorder.command_errors += 1

    def head_for(self, v: int, station: int) -> bool:
        """Whether vehicle v is parked or on its way to park at the end of ``station``: sent there now if it
        was not, or if its way there was cut; False where no route leaves its edge for it."""
        st = self.state
        if self.stations[v] == station and st.parked[v] and not self.controller.cut(st, v):
            return True
        route = None if st.on_internal[v] else self.router.route(int(st.arc[v]), station)
        if route is None or len(route) < 2:  # SUMO takes no new route mid-junction
            return False
        self.unpark(v)
        edge = self.topology.arc_ids[station]
        if self.set_route(v, tuple(route)) and self.sim.set_stop(
                st.vehicles[v], edge, max(self.topology.arc_length[station] - 1.0, 0.1), self.stop_lane(edge),
                PARK_S, park=True):
            st.parked[v], self.stations[v] = True, station
            return True
        self.recorder.command_errors += 1
        return False

    def unpark(self, v: int) -> None:
        """End vehicle v's parking: resume it, or drop the parking stop it has not reached yet."""
        st = self.state
        if st.parked[v]:
            vid = st.vehicles[v]
            ok = self.sim.resume(vid) if self.sim.is_stopped(vid) else self.sim.cancel_next_stop(vid)
            if not ok:
                self.recorder.command_errors += 1
            st.parked[v] = False
            self.stations[v] = -1

    def watch_stall(self, v: int, t: float, speed: float) -> None:
        """A vehicle on its way that has stood still for ``stall_s`` (a jam, a blocked lane with
        teleporting off) gives its task back, parks, and is not dispatched again until it moves."""
        st = self.state
        if speed > STILL_MPS:  # the common case, decided before reading the fleet state
            st.still_since[v] = np.nan
            st.stalled[v] = False
            return
        k = st.target[v]
        on_way = k >= 0 and not st.parked[v] and not (st.stop_set[v] and st.arc[v] == st.task_arc[k])
        if not on_way:
            st.still_since[v] = np.nan
        elif np.isnan(st.still_since[v]):
            st.still_since[v] = t
        elif t - st.still_since[v] >= self.job.stall_s:
            self.recorder.stalls += 1
            self.released |= bool(st.committed[v])
            self.release(v)
            self.park(v)
            st.stalled[v] = True
            st.still_since[v] = np.nan

    def missed_stop(self, v: int) -> bool:
        st = self.state
        if not st.stop_set[v] or self.sim.has_stops(st.vehicles[v]):
            return False
        self.release(v)
        self.recorder.missed_stops += 1
        return True

    def lose(self, v: int) -> None:
        self.released |= bool(self.state.committed[v])
        super().lose(v)
