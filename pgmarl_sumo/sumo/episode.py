"""One (strategy, episode) in SUMO: the step loop, written once, with hooks for who drives.

:class:`Episode` is the fixed skeleton: start SUMO → insert the fleet at its
depots → each step: apply due closures → ``simulationStep`` → read the fleet
→ finish services, lose vehicles, note edge entries → :meth:`Episode.control`
→ record. It ends when every task is done, when the remaining tasks are
unreachable and no closure change is pending, or at the horizon (tasks left:
``timeout``, or ``unreachable`` if no fleet vehicle can reach them then).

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
from pgmarl_sumo.sumo.job import Job, sumo_command
from pgmarl_sumo.sumo.knowledge import ClosureInfo
from pgmarl_sumo.sumo.live_closures import LiveClosures
from pgmarl_sumo.sumo.recorder import Recorder
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.sim import Simulator, StepEvents
from pgmarl_sumo.sumo.state import FleetState, TaskStatus
from pgmarl_sumo.sumo.traveltimes import LiveTravelTimes

FLEET_TYPE = "inspector"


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
        """Routes under the true closures: what is reachable."""
        self.state = FleetState.create(len(job.depots), job.tasks, self.topology)
        self.depot_arc = np.array([self.topology.arc_index(e) for e, _ in job.depots], dtype=np.int64)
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
                self.setup()
                odometers = np.zeros(st.n)
            while True:
                with self.span("loop_s"):
                    t = sim.time
                    if self.travel:
                        self.travel.on_step(t)
                    changed = self.closures.due(t) and self.closures.apply(t)
                if changed:
                    self.timed(self.on_closure)
                with self.span("loop_s"):
                    done = t >= job.end_s or (t > job.begin_s and self.settled())
                if done:
                    break
                with self.span("loop_s"):  # the step's reading of its events; simulationStep is sumo_s
                    sumo_before = sim.sumo_s
                    events = sim.step()
                    self.clock["loop_s"] -= sim.sumo_s - sumo_before
                    t = sim.time
                    self.closures.on_departed(events.departed)
                    self.recorder.on_step(events)
                    entered, finished = self.observe(events, t, odometers)
                self.timed(self.control, t, entered, finished)
                yield t
            with self.span("setup_s"):
                sim.close()  # SUMO writes its output files on close
        with self.span("setup_s"):
            result = self.recorder.result(st, set(self.unreachable_tasks().tolist()), job.begin_s,
                                          job.horizon_s, odometers, job.sumo_dir)
        return {**result, "closures_applied": self.closures.applied, "reroutes": self.closures.reroutes,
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
        for vid, r in readings.items():
            v = index[vid]
            st.lane_pos[v] = r.lane_pos
            odometers[v] = r.odometer
            st.on_internal[v] = r.road.startswith(":")
            if r.road and not st.on_internal[v]:
                arc = self.topology.find_arc(r.road)
                if arc != st.arc[v]:
                    st.enter(v, arc)
                    if arc >= 0:
                        entered.append(v)
                        self.recorder.on_entry(v, arc, t)
            self.watch_stall(v, t, r.speed)
        finished = [index[v] for v in events.stops_ended if v in index]
        finished += [index[v] for v in events.teleports_ended if v in index and self.missed_stop(index[v])]
        self.recorder.sample(t, readings, [vid for v, vid in enumerate(st.vehicles)
                                           if not st.on_road[v] and not st.lost[v]])
        self.closures.knowledge.sighted(t, st.arc[entered])
        return entered, finished

    def timed(self, fn, *args) -> None:
        """Run a controller hook, its time counted as ``compute_s``."""
        with self.span("compute_s"):
            fn(*args)

    def unreachable_tasks(self) -> np.ndarray:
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
        st = self.state
        if (st.status == TaskStatus.DONE).all():
            return True
        if (st.status == TaskStatus.ASSIGNED).any() or math.isfinite(self.closures.next_change()):
            return False
        left = st.open_tasks()
        return left.size > 0 and left.size == self.unreachable_tasks().size
