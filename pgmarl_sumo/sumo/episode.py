"""One (strategy, episode) in SUMO: the step loop, written once, with hooks for who drives.

:class:`Episode` is the fixed skeleton: start SUMO → insert the fleet at its
depots → each step: apply due closures → ``simulationStep`` → read the fleet
→ finish services, lose vehicles, note edge entries → :meth:`Episode.control`
→ record. Which tasks count is fixed before it starts
(:mod:`pgmarl_sumo.sumo.reach`: reachable from a depot under the true closures); it ends
when every reachable task is done, when nothing the fleet could still do is left (every
vehicle lost, or no remaining task reachable from where the fleet is, with no closure
change pending), or at the horizon. A reachable task left open is ``timeout``: the episode
failed.

:class:`~pgmarl_sumo.sumo.controlled.ControlledEpisode` drives with one of our controllers
(:mod:`pgmarl_sumo.sumo.controllers`) and applies their decisions through the
simulator (:mod:`pgmarl_sumo.sumo.controlled`). The
``sumo-taxi`` peer is :class:`pgmarl_sumo.sumo.taxi.TaxiEpisode`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Generator, Iterator
from contextlib import contextmanager

import numpy as np

from pgmarl_sumo.core.closures import ClosureSchedule
from pgmarl_sumo.sumo.adapter import SumoNetwork, load_network
from pgmarl_sumo.sumo.bound import free_flow_router, makespan_bound
from pgmarl_sumo.sumo.job import Job, sumo_command
from pgmarl_sumo.sumo.knowledge import ClosureInfo
from pgmarl_sumo.sumo.live_closures import LiveClosures
from pgmarl_sumo.sumo.reach import reachable_tasks
from pgmarl_sumo.sumo.recorder import Recorder
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.sim import Simulator, StepEvents
from pgmarl_sumo.sumo.state import FleetState, TaskStatus
from pgmarl_sumo.sumo.traveltimes import LiveTravelTimes

FLEET_TYPE = "inspector"
#: the task states as plain ints (an IntEnum member lookup costs a microsecond in every step)
_DONE, _ASSIGNED = int(TaskStatus.DONE), int(TaskStatus.ASSIGNED)


class Episode:
    """The step loop; subclasses say how the fleet is driven (:meth:`control`)."""

    person_capacity = 0

    def __init__(self, job: Job, sim: Simulator | None = None, network: SumoNetwork | None = None) -> None:
        self.job = job
        self.network = network or load_network(job.sumocfg, vclass=job.vclass)
        self.topology = self.network.topology
        self.router = TurnRouter(self.network, job.weight)
        self.sim = sim or Simulator(gui=job.gui)
        self.travel = LiveTravelTimes(self.sim, self.router) if job.weight == "traveltime" else None
        runtime = ClosureSchedule.from_objects(job.closures)  # validated as LiveClosures resolves them
        static = ClosureSchedule.from_objects(job.static_closures)
        self.closures = LiveClosures(self.sim, self.network, runtime, static,
                                     ClosureInfo.parse(job.closure_info))
        self.reach = self.router if self.closures.knowledge.exact else TurnRouter(self.closures.truth)
        """Routes under the true closures as they are now: what the fleet can still reach."""
        self.state = FleetState.create(len(job.depots), job.tasks, self.topology)
        self.depot_arc = np.array([self.topology.arc_index(e) for e, _ in job.depots], dtype=np.int64)
        self.reachable = reachable_tasks(self.network, self.closures.schedule, self.depot_arc,
                                         self.state.task_arc, job.begin_s + self.state.release_s,
                                         job.begin_s, job.end_s)
        """Tasks some execution could reach: those the episode is scored on, the same for every strategy."""
        self.recorder = Recorder(job.decision_window_s, job.sample_s)
        self.clock = {"setup_s": 0.0, "loop_s": 0.0, "compute_s": 0.0}

    # --- hooks ------------------------------------------------------------------------------
    def sumo_args(self) -> list[str]:
        return sumo_command(self.job)

    def type_params(self) -> dict[str, str]:
        """Parameters of the fleet's vType."""
        return {}

    def setup(self) -> None:
        """After the fleet is inserted."""

    def control(self, t: float, entered: list[int], finished: list[int]) -> None:
        """Once per step, after the fleet was read."""
        raise NotImplementedError

    def on_closure(self) -> None:
        """After the platform learned of a closure change (it altered the Topology's mask)."""

    def on_sighted(self, vehicles: list[int]) -> None:
        """After a closure started at the junction each of ``vehicles`` is heading into (they see it)."""

    def on_arrival(self, tasks: np.ndarray) -> None:
        """After ``tasks`` were released (they are open now)."""

    def idle_vehicles(self) -> int:
        """Fleet vehicles on the road with no task to drive to or serve."""
        st = self.state
        return int((st.on_road & ~st.lost & (st.target < 0)).sum())

    def missed_stop(self, v: int) -> bool:
        """After vehicle v's teleport: whether it jumped past its service stop (then it is released)."""
        return False

    def lose(self, v: int) -> None:
        """Vehicle v left the simulation."""
        self.state.lose(v)

    def watch_stall(self, v: int, t: float, speed: float) -> None:
        """Track how long vehicle v has stood still on its way to a task."""

    # --- the loop ---------------------------------------------------------------------------
    def run(self) -> dict:
        """Run the episode; timing: ``setup_s`` (start, fleet, close, records), ``loop_s`` (the loop's
        own work), ``compute_s`` (controllers) and ``sumo_s`` (``simulationStep``) add up to ``wall_s``."""
        steps = self.steps()
        while True:
            try:
                next(steps)
            except StopIteration as end:
                return end.value

    def steps(self) -> Generator[float, None, dict]:
        """The loop, paused after each step's :meth:`control` (yields the SUMO time); returns
        :meth:`run`'s result. Closing the generator early closes the simulation."""
        job, sim, st = self.job, self.sim, self.state
        wall = time.perf_counter()
        with sim:
            with self.span("setup_s"):
                sim.start(self.sumo_args())
                self.closures.apply(sim.time, initial=True)
                fleet_type = job.vtype or FLEET_TYPE
                sim.add_fleet_type(fleet_type, job.vclass, self.type_params(), exists=job.vtype is not None)
                for vid, (edge, pos) in zip(st.vehicles, job.depots, strict=True):
                    if sim.add_vehicle(vid, edge, pos, fleet_type, self.person_capacity):
                        st.set_route(st.index[vid], (self.topology.arc_index(edge),))
                    else:  # a closure holds its depot: it never enters, and counts as lost
                        self.lose(st.index[vid])
                bound = self.bound(fleet_type)
                self.setup()
                odometers = np.zeros(st.n)
            clock, perf = self.clock, time.perf_counter
            t = sim.time
            while True:  # timed by hand: a context manager per step would cost more than what it times
                t0 = perf()
                if self.travel:
                    self.travel.on_step(t)
                due = self.closures.due(t)
                changed = due and self.closures.apply(t, fleet_arcs=st.arc[st.arc >= 0])
                seen = self.heading_into(self.closures.started) if due and self.closures.started.size else []
                arrived = st.arrive(t - job.begin_s)
                if changed or seen or arrived.size:
                    clock["loop_s"] += perf() - t0
                    if changed:
                        self.timed(self.on_closure)
                    if seen:
                        self.timed(self.on_sighted, seen)
                    if arrived.size:
                        self.timed(self.on_arrival, arrived)
                    t0 = perf()
                if t >= job.end_s or (t > job.begin_s and self.settled()):
                    clock["loop_s"] += perf() - t0
                    break
                sumo_before = sim.sumo_s  # reading the step's events is loop_s; simulationStep is sumo_s
                events = sim.step()
                t = sim.time
                if events.departed:
                    self.closures.on_departed(events.departed)
                self.recorder.on_step(events, t, self.idle_vehicles())
                entered, finished = self.observe(events, t, odometers)
                t1 = perf()
                clock["loop_s"] += t1 - t0 - (sim.sumo_s - sumo_before)
                self.control(t, entered, finished)
                clock["compute_s"] += perf() - t1
                yield t
            with self.span("setup_s"):
                sim.close()  # SUMO writes its output files on close
        with self.span("setup_s"):
            result = self.recorder.result(st, self.reachable, job.begin_s, job.horizon_s, odometers,
                                          job.sumo_dir)
        return {**result, "makespan_bound_s": bound, "closures_applied": self.closures.applied,
                "reroutes": self.closures.reroutes,
                "sumo_s": sim.sumo_s, **self.clock, "wall_s": time.perf_counter() - wall}

    @contextmanager
    def span(self, name: str) -> Iterator[None]:
        """Add the wall time of the block to ``self.clock[name]``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.clock[name] += time.perf_counter() - t0

    def observe(self, events: StepEvents, t: float, odometers: np.ndarray) -> tuple[list[int], list[int]]:
        """Update the fleet state from a step; returns (vehicles that entered an edge, stops that ended)."""
        st, index = self.state, self.state.index
        for vid in events.departed:
            if vid in index:
                self.sim.subscribe(vid)
                st.on_road[index[vid]] = True
        for vid in events.arrived:
            if vid in index:
                self.lose(index[vid])
        readings = self.sim.readings()
        entered = []
        find_arc = self.topology.find_arc
        for vid, r in readings.items():
            v = index[vid]
            st.lane_pos[v] = r.lane_pos
            odometers[v] = r.odometer
            road = r.road
            st.on_internal[v] = internal = road.startswith(":")
            if road and not internal:
                arc = find_arc(road)
                if arc != st.arc[v]:
                    st.enter(v, arc)
                    if arc >= 0:
                        entered.append(v)
                        self.recorder.on_entry(v, arc, t)
            self.watch_stall(v, t, r.speed)
        for vid in events.stops_started:
            if vid in index:
                st.start_service(index[vid], t)
        finished = [index[v] for v in events.stops_ended if v in index]
        if events.teleports_ended:
            finished += [index[v] for v in events.teleports_ended
                         if v in index and self.missed_stop(index[v])]
        if self.recorder.sample_due(t):
            self.recorder.sample(t, readings, [vid for v, vid in enumerate(st.vehicles)
                                               if not st.on_road[v] and not st.lost[v]])
        if entered:
            self.closures.knowledge.sighted(t, st.arc[entered])
        return entered, finished

    def bound(self, fleet_type: str) -> float:
        """The episode's free-flow makespan bound (:mod:`pgmarl_sumo.sumo.bound`) over its reachable tasks,
        from the depots of the vehicles that entered (NaN where it is not computed)."""
        st, job = self.state, self.job
        entered = [v for v in range(st.n) if not st.lost[v]]
        if not entered or self.network.speed_limit is None:
            return math.nan
        top = self.sim.top_speed(fleet_type, [st.vehicles[v] for v in entered])
        router = free_flow_router(self.network, self.closures.schedule, job.begin_s, job.end_s, *top)
        depots = [(int(self.depot_arc[v]), job.depots[v][1]) for v in entered]
        keep = np.flatnonzero(self.reachable)
        return makespan_bound(router, depots, [job.tasks[k] for k in keep], st.task_arc[keep])

    def heading_into(self, arcs: np.ndarray) -> list[int]:
        """Fleet vehicles on the road heading into a junction that one of ``arcs`` leaves."""
        st, topo = self.state, self.topology
        on = np.flatnonzero((st.arc >= 0) & ~st.lost)
        return on[np.isin(topo.arc_dst[st.arc[on]], topo.arc_src[arcs])].tolist()

    def timed(self, fn, *args) -> None:
        """Run a controller hook, its time counted as ``compute_s``."""
        with self.span("compute_s"):
            fn(*args)

    def stranded(self) -> np.ndarray:
        """Open tasks the network under the closures as they are admits no route to from any fleet vehicle's
        position or (for one not on the road yet) its depot (cost fields cached per closure set)."""
        st = self.state
        left = st.open_tasks()
        pending = ~st.on_road & ~st.lost & (st.arc < 0)
        sources = np.concatenate([st.arc[st.arc >= 0], self.depot_arc[pending]])
        if left.size == 0 or sources.size == 0:
            return left
        reach = [np.isfinite(self.reach.costs_to(int(st.task_arc[k]))[sources]).any() for k in left]
        return left[~np.array(reach)]

    def settled(self) -> bool:
        """Whether nothing is left to do: every reachable task done, every vehicle lost, or (no task held and
        no closure change pending) no open reachable task the fleet can reach from where it is."""
        st = self.state
        status = st.status
        left = self.reachable & (status != _DONE)
        if not left.any() or st.lost.all():
            return True
        if (status == _ASSIGNED).any() or math.isfinite(self.closures.next_change()):
            return False
        return not np.isin(np.flatnonzero(left), self.stranded(), invert=True).any()
