"""One (strategy, episode) of the inspection fleet in SUMO, driven through libsumo.

:func:`run_job` runs in its own process (libsumo holds one simulation per
process). Each step: apply due closures (libsumo permissions; background
vehicles whose remaining route uses a newly closed edge are rerouted) →
``simulationStep`` → read subscriptions → finish services whose stop ended →
dispatch → decide next edges → count safety signals → sample trajectories.

Fleet vehicles (vType ``inspector``, vClass of the adapter) depart from their
depots at t = begin. Service = a stop of ``service_s`` on the task edge at
``pos``. How a vehicle chooses its way is the controller's business
(:mod:`pgmarl_sumo.sumo.controllers`). A vehicle left without a task parks on
its edge until it gets one. The episode ends when every task is done, when
the remaining tasks are unreachable and no closure change is pending, or at
the horizon (tasks left: ``timeout``, or ``unreachable`` if no fleet vehicle
can reach them at that time).

Metrics: collisions (``simulation.getCollisions`` with ``--collision.action
warn --collision.check-junctions``) involving fleet vehicles; near misses
(SSM conflicts of fleet vehicles: TTC < 3 s, DRAC > 3 m/s², PET < 2 s);
teleports and emergency stops network-wide; fleet conflicts = two fleet
vehicles entering the same edge within ``decision_window_s``.
"""

from __future__ import annotations

import math
import time
import traceback
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.closures import Closure, ClosureSchedule
from pgmarl_sumo.sumo.adapter import SumoNetwork, load_network
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.tasks import Task

FLEET_TYPE = "inspector"
PARK_S = 1e7


@dataclass(frozen=True)
class Job:
    """Everything one worker needs; plain data so it crosses a spawn boundary."""

    strategy: str
    episode: int
    seed: int
    sumocfg: str
    tasks: tuple[Task, ...]
    depots: tuple[tuple[str, float], ...]
    closures: tuple[Closure, ...]
    static_closures: tuple[Closure, ...]
    horizon_s: float
    policy_file: str | None = None
    vclass: str = "delivery"
    decision_window_s: float = 10.0
    sample_s: float = 1.0
    out_dir: str = "."
    gui: bool = False
    taxi_dispatch: str = "greedy"
    extra_args: tuple[str, ...] = field(default=())


def sumo_command(job: Job, binary: str) -> list[str]:
    """The SUMO command line of a job: the scenario plus safety outputs and the seed."""
    out = Path(job.out_dir)
    fleet = ",".join(f"insp{i}" for i in range(len(job.depots)))
    return [
        binary, "-c", job.sumocfg, "--seed", str(job.seed),
        "--collision.action", "warn", "--collision.check-junctions", "true",
        "--device.ssm.explicit", fleet, "--device.ssm.file", str(out.resolve() / "ssm.xml"),
        "--device.ssm.measures", "TTC DRAC PET", "--device.ssm.thresholds", "3.0 3.0 2.0",
        "--device.ssm.range", "50", "--device.ssm.extratime", "5", "--device.ssm.trajectories", "false",
        "--device.ssm.geo", "false", "--device.ssm.write-positions", "false",
        "--device.ssm.write-lane-positions", "false", "--duration-log.statistics", "false",
        "--no-warnings", "true", "--no-step-log", "true",
        "--duration-log.disable", "true", "--ignore-route-errors", "true",
        "--end", str(job.horizon_s + 1),
        *job.extra_args,
    ]


def count_ssm_conflicts(path: Path) -> int:
    """Number of ``<conflict>`` records in an SSM output file (0 if absent)."""
    if not path.exists():
        return 0
    try:
        return sum(1 for el in ET.parse(path).getroot().iter("conflict"))
    except ET.ParseError:
        return 0


def run_job(job: Job) -> dict:
    """Run one job; never raises: a failure comes back as ``{"error": ...}``."""
    start = time.perf_counter()
    try:
        Path(job.out_dir).mkdir(parents=True, exist_ok=True)
        if job.strategy == "sumo-taxi":
            from pgmarl_sumo.sumo.taxi import TaxiEpisode as Episode
        else:
            Episode = FleetEpisode
        result = Episode(job).run()
    except Exception as exc:  # one failed episode must not lose the others
        return {"strategy": job.strategy, "episode": job.episode, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "compute_s": time.perf_counter() - start}
    result["error"] = ""
    return result


class SumoSession:
    """One libsumo (or traci, for the GUI) simulation with the shared bookkeeping."""

    def __init__(self, job: Job) -> None:
        self.job = job
        self.network: SumoNetwork = load_network(job.sumocfg, vclass=job.vclass)
        self.topology = self.network.topology
        self.router = TurnRouter(self.network)
        self.runtime = ClosureSchedule.from_objects(job.closures).validate(self.network)
        self.static = ClosureSchedule.from_objects(job.static_closures).validate(self.network)
        self.schedule = self.runtime + self.static
        self.change_times = sorted(t for t in self.runtime.change_times() if t > 0)
        self.sumo_s = 0.0
        self.controller_s = 0.0
        self.rows: list[tuple] = []
        self.collisions = self.teleports = self.fleet_teleports = self.emergency = 0
        self.closures_applied = self.reroutes = 0
        self._saved_perm: dict[str, tuple[list[str], list[str]]] = {}

    # --- SUMO lifecycle -------------------------------------------------------------
    def start(self) -> None:
        import sumo

        if self.job.gui:
            import traci as sim

            sim.start([*self.command(str(Path(sumo.SUMO_HOME) / "bin" / "sumo-gui")),
                       "--start", "--quit-on-end"])
        else:
            import libsumo as sim

            sim.start(self.command(str(Path(sumo.SUMO_HOME) / "bin" / "sumo")))
        self.sim = sim
        import traci.constants as tc

        self.tc = tc
        sim.simulation.subscribe([tc.VAR_DEPARTED_VEHICLES_IDS, tc.VAR_STOP_ENDING_VEHICLES_IDS,
                                  tc.VAR_TELEPORT_STARTING_VEHICLES_IDS,
                                  tc.VAR_EMERGENCYSTOPPING_VEHICLES_IDS, tc.VAR_ARRIVED_VEHICLES_IDS,
                                  tc.VAR_TELEPORT_ENDING_VEHICLES_IDS])
        self.apply_closures(0.0, initial=True)

    def command(self, binary: str) -> list[str]:
        """The SUMO command line (subclasses add options)."""
        return sumo_command(self.job, binary)

    def close(self) -> None:
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.close()
            self.sim = None

    def step(self) -> dict:
        """Advance one step; returns the simulation subscription results."""
        t0 = time.perf_counter()
        self.sim.simulationStep()
        self.sumo_s += time.perf_counter() - t0
        res = self.sim.simulation.getSubscriptionResults()
        tc = self.tc
        self.teleports += len(res[tc.VAR_TELEPORT_STARTING_VEHICLES_IDS])
        self.fleet_teleports += sum(v.startswith("insp") for v in res[tc.VAR_TELEPORT_STARTING_VEHICLES_IDS])
        self.emergency += len(res[tc.VAR_EMERGENCYSTOPPING_VEHICLES_IDS])
        for c in self.sim.simulation.getCollisions():
            if c.collider.startswith("insp") or c.victim.startswith("insp"):
                self.collisions += 1
        return res

    @property
    def time(self) -> float:
        return self.sim.simulation.getTime()

    # --- closures -------------------------------------------------------------------
    def _lanes_of(self, target: str) -> list[str]:
        """The lanes a closure target names: every lane of an edge, or the lane itself."""
        try:
            return [f"{target}_{i}" for i in range(self.sim.edge.getLaneNumber(target))]
        except self.sim.TraCIException:
            return [target]

    def apply_closures(self, t: float, initial: bool = False) -> bool:
        """Make SUMO's permissions and the Topology mask match the runtime schedule at t.

        Static closures of the scenario are enforced by SUMO's own rerouters;
        they only enter the Topology mask. Returns whether the mask changed.
        """
        want = {c.target for c in self.runtime.active(t)}
        for target in sorted(want - set(self._saved_perm)):
            for lane in self._lanes_of(target):
                self._saved_perm.setdefault(target, ([], []))
                self._saved_perm[target][0].append(lane)
                self._saved_perm[target][1].append(
                    (list(self.sim.lane.getAllowed(lane)), list(self.sim.lane.getDisallowed(lane))))
                self.sim.lane.setDisallowed(lane, ["all"])
            self.closures_applied += 1
        for target in sorted(set(self._saved_perm) - want):
            lanes, perms = self._saved_perm.pop(target)
            for lane, (allowed, disallowed) in zip(lanes, perms, strict=True):
                if allowed:
                    self.sim.lane.setAllowed(lane, allowed)
                else:
                    self.sim.lane.setDisallowed(lane, disallowed)
        changed = self.schedule.apply(self.network, t).size > 0
        if changed and not initial:
            self.reroute_background()
        return changed

    def reroute_background(self) -> None:
        """Reroute non-fleet vehicles whose remaining route enters a closed edge."""
        closed = {self.topology.arc_ids[a] for a in np.flatnonzero(self.topology.closed)}
        closed |= {c.target for c in self.runtime.active(self.time)}
        sim = self.sim
        for v in sim.vehicle.getIDList():
            if v.startswith("insp"):
                continue
            route = sim.vehicle.getRoute(v)
            if closed.intersection(route[sim.vehicle.getRouteIndex(v) + 1:]):
                try:
                    sim.vehicle.rerouteTraveltime(v)
                    self.reroutes += 1
                except self.sim.TraCIException:
                    pass

    def next_change(self, t: float) -> float:
        """Time of the next runtime closure change after t (inf if none)."""
        later = [c for c in self.change_times if c > t]
        return later[0] if later else math.inf

    def ssm_conflicts(self) -> int:
        return count_ssm_conflicts(Path(self.job.out_dir) / "ssm.xml")

    def sample(self, t: float, subs: dict) -> None:
        """Record one trajectory row per fleet vehicle on the road."""
        tc = self.tc
        for v, r in subs.items():
            x, y = r[tc.VAR_POSITION]
            self.rows.append((t, v, r[tc.VAR_ROAD_ID], r[tc.VAR_LANEPOSITION], x, y, r[tc.VAR_SPEED]))

    def trajectories(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows, columns=["time_s", "vehicle", "edge", "pos", "x", "y", "speed"])


class FleetEpisode(SumoSession):
    """Fleet vehicles scheduled by one of our controllers."""

    fleet_type = FLEET_TYPE
    person_capacity = 0

    def __init__(self, job: Job) -> None:
        super().__init__(job)
        n, m = len(job.depots), len(job.tasks)
        self.vehicles = [f"insp{i}" for i in range(n)]
        self.index = {vid: i for i, vid in enumerate(self.vehicles)}
        self.task_arc = np.array([self.topology.arc_index(t.edge) for t in job.tasks], dtype=np.int64)
        self.task_state = np.zeros(m, dtype=np.int64)  # 0 open, 1 committed, 2 done
        self.task_vehicle = np.full(m, -1, dtype=np.int64)
        self.done_at = np.full(m, np.nan)
        self.target = np.full(n, -1, dtype=np.int64)  # task per vehicle
        self.committed = np.zeros(n, dtype=bool)  # stop set on the target's edge
        self.arc = np.full(n, -1, dtype=np.int64)  # current non-internal arc
        self.lane_pos = np.zeros(n)
        self.parked = np.zeros(n, dtype=bool)
        self.on_road = np.zeros(n, dtype=bool)
        self.on_internal = np.zeros(n, dtype=bool)
        self.lost = np.zeros(n, dtype=bool)
        self.missed_stops = 0
        self.command_errors = 0
        self.decisions = 0
        self.conflicts = 0
        self._last_entry: dict[int, tuple[float, int]] = {}
        self.controller = self.make_controller()

    # --- vehicle commands -----------------------------------------------------------
    def set_route(self, v: int, arcs: list[int]) -> bool:
        """Replace vehicle v's route; a refusal (e.g. mid-junction) is counted, not raised."""
        try:
            self.sim.vehicle.setRoute(self.vehicles[v], [self.topology.arc_ids[a] for a in arcs])
        except self.sim.TraCIException:
            self.command_errors += 1
            return False
        return True

    def stop_lane(self, edge: str) -> int:
        """Index of the first fleet lane of ``edge`` that no closure holds now."""
        closed = {c.target for c in self.runtime.active(self.time)}
        lanes = [lane for lane in self.network.lanes[edge] if lane not in closed] or self.network.lanes[edge]
        return int(lanes[0].rsplit("_", 1)[1])

    def commit(self, v: int, k: int) -> bool:
        """Set the service stop of task k for vehicle v (its route must reach the edge)."""
        task = self.job.tasks[k]
        try:
            self.sim.vehicle.setStop(self.vehicles[v], task.edge, task.pos, self.stop_lane(task.edge),
                                     task.service_s)
        except self.sim.TraCIException:
            return False
        self.committed[v] = True
        self.task_state[k] = 1
        self.task_vehicle[k] = v
        return True

    def release(self, v: int) -> None:
        """Drop vehicle v's target (and its service stop if one was set)."""
        k = self.target[v]
        if k >= 0 and self.committed[v]:
            try:
                self.sim.vehicle.replaceStop(self.vehicles[v], 0, "")
            except self.sim.TraCIException:
                pass
            self.task_state[k] = 0
            self.task_vehicle[k] = -1
        self.committed[v] = False
        self.target[v] = -1

    def park(self, v: int) -> None:
        """Park vehicle v at the end of its current edge, or of the next one, until it gets a task."""
        if self.parked[v] or self.lost[v]:
            return
        sim, vid = self.sim, self.vehicles[v]
        route = list(sim.vehicle.getRoute(vid))
        here = sim.vehicle.getRouteIndex(vid)
        if here + 1 == len(route):
            nxt = self.network.next_arcs(self.topology.arc_index(route[here]))
            open_ = [a for a in nxt if not self.topology.closed[a]] or list(nxt)
            if open_:
                route.append(self.topology.arc_ids[open_[0]])
                self.set_route(v, [self.topology.arc_index(e) for e in route[here:]])
        for edge in route[here:here + 2]:
            length = self.topology.arc_length[self.topology.arc_index(edge)]
            try:
                sim.vehicle.setStop(vid, edge, max(length - 1.0, 0.1), self.stop_lane(edge), PARK_S, flags=1)
            except sim.TraCIException:
                continue
            self.parked[v] = True
            return
        self.command_errors += 1

    def missed_stop(self, v: int) -> bool:
        """After a teleport: if vehicle v jumped past its service stop, release its task."""
        if not self.committed[v] or self.sim.vehicle.getStops(self.vehicles[v]):
            return False
        self.release(v)
        self.missed_stops += 1
        return True

    def lose(self, v: int) -> None:
        """Vehicle v left the simulation (route ended or removed): free its task, count it."""
        self.release(v)
        self.lost[v] = True
        self.on_road[v] = False
        self.arc[v] = -1

    def unpark(self, v: int) -> None:
        """End vehicle v's parking: resume it, or drop the parking stop it has not reached yet."""
        if self.parked[v]:
            vid = self.vehicles[v]
            try:
                if self.sim.vehicle.isStopped(vid):
                    self.sim.vehicle.resume(vid)
                else:
                    self.sim.vehicle.replaceStop(vid, 0, "")
            except self.sim.TraCIException:
                self.command_errors += 1
            self.parked[v] = False

    def make_controller(self):
        from pgmarl_sumo.sumo.controllers import make_controller

        return make_controller(self.job.strategy, self)

    # --- the loop -------------------------------------------------------------------
    def create_type(self) -> None:
        """The fleet's vType: a default car of the fleet vClass, painted yellow."""
        sim = self.sim
        sim.vehicletype.copy("DEFAULT_VEHTYPE", self.fleet_type)
        sim.vehicletype.setVehicleClass(self.fleet_type, self.job.vclass)
        sim.vehicletype.setColor(self.fleet_type, (255, 200, 0, 255))

    def setup_fleet(self) -> None:
        """Create the fleet's vType and insert one vehicle per depot."""
        self.create_type()
        for i, (edge, pos) in enumerate(self.job.depots):
            rid = f"depot{i}"
            self.sim.route.add(rid, [edge])
            self.sim.vehicle.add(self.vehicles[i], rid, typeID=self.fleet_type, depart="now",
                                 departPos=str(pos), departLane="best",
                                 personCapacity=self.person_capacity)

    def subscribe(self, vid: str) -> None:
        tc = self.tc
        self.sim.vehicle.subscribe(vid, [tc.VAR_ROAD_ID, tc.VAR_LANEPOSITION, tc.VAR_SPEED,
                                         tc.VAR_POSITION, tc.VAR_DISTANCE])

    def record_entry(self, v: int, arc: int, t: float) -> None:
        last = self._last_entry.get(arc)
        if last is not None and last[1] != v and t - last[0] <= self.job.decision_window_s:
            self.conflicts += 1
        self._last_entry[arc] = (t, v)

    def run(self) -> dict:
        job = self.job
        self.start()
        try:
            self.setup_fleet()
            index = self.index
            tc = self.tc
            distance = np.zeros(len(self.vehicles))
            next_sample = 0.0
            while True:
                t = self.time
                if any(abs(t - c) < 1e-6 for c in self.change_times) and self.apply_closures(t) \
                        and self.dispatched:
                    self.timed(self.controller.on_closure)
                if t >= job.horizon_s or (t > 0 and self.settled(t)):
                    break
                res = self.step()
                t = self.time
                for vid in res[tc.VAR_DEPARTED_VEHICLES_IDS]:
                    if vid in index:
                        self.subscribe(vid)
                        self.on_road[index[vid]] = True
                for vid in res[tc.VAR_ARRIVED_VEHICLES_IDS]:
                    if vid in index:
                        self.lose(index[vid])
                subs = {v: r for v, r in self.sim.vehicle.getAllSubscriptionResults().items() if v in index}
                entered = []
                for vid, r in subs.items():
                    v = index[vid]
                    road = r[tc.VAR_ROAD_ID]
                    self.lane_pos[v] = r[tc.VAR_LANEPOSITION]
                    distance[v] = r[tc.VAR_DISTANCE]
                    self.on_internal[v] = road.startswith(":")
                    if road and not road.startswith(":"):
                        arc = self.topology.find_arc(road)
                        if arc != self.arc[v]:
                            self.arc[v] = arc
                            if arc >= 0:
                                entered.append(v)
                                self.record_entry(v, arc, t)
                finished = [index[v] for v in res[tc.VAR_STOP_ENDING_VEHICLES_IDS] if v in index]
                for vid in res[tc.VAR_TELEPORT_ENDING_VEHICLES_IDS]:
                    if vid in index and self.missed_stop(index[vid]):
                        finished.append(index[vid])
                self.timed(self.control, t, entered, finished)
                if t >= next_sample:
                    self.sample(t, subs)
                    next_sample = t + job.sample_s
            self.close()  # SUMO writes the SSM file on close
            return self.result(distance)
        finally:
            self.close()

    dispatched = False

    def control(self, t: float, entered: list[int], finished: list[int]) -> None:
        """Finish services, dispatch (first once the whole fleet is on the road), steer."""
        for v in finished:
            self.finish_service(v, t)
        if not self.dispatched:
            if not (self.on_road | self.lost).all():
                return
            self.dispatched = True
            self.controller.dispatch()
        elif finished:
            self.controller.dispatch()
        if entered:
            self.controller.on_enter(entered)

    def timed(self, fn, *args) -> None:
        t0 = time.perf_counter()
        fn(*args)
        self.controller_s += time.perf_counter() - t0

    def finish_service(self, v: int, t: float) -> None:
        k = self.target[v]
        if k < 0 or not self.committed[v] or self.arc[v] != self.task_arc[k]:
            return
        self.task_state[k] = 2
        self.done_at[k] = t
        self.committed[v] = False
        self.target[v] = -1

    def unreachable_tasks(self) -> np.ndarray:
        """Open tasks no fleet vehicle on the road can reach now (cost fields cached per closure set)."""
        left = np.flatnonzero(self.task_state == 0)
        on = self.arc[self.arc >= 0]
        if left.size == 0 or on.size == 0:
            return np.zeros(0, dtype=np.int64)
        reach = [np.isfinite(self.router.costs_to(int(self.task_arc[k]))[on]).any() for k in left]
        return left[~np.array(reach)]

    def settled(self, t: float) -> bool:
        if (self.task_state == 2).all():
            return True
        if (self.task_state == 1).any() or math.isfinite(self.next_change(t)):
            return False
        left = np.flatnonzero(self.task_state == 0)
        return left.size > 0 and left.size == self.unreachable_tasks().size

    def result(self, distance: np.ndarray) -> dict:
        job = self.job
        unreachable = set(self.unreachable_tasks().tolist())
        status = ["done" if s == 2 else "unreachable" if k in unreachable else "timeout"
                  for k, s in enumerate(self.task_state)]
        done = self.task_state == 2
        tasks = pd.DataFrame({
            "task_id": [t.task_id for t in job.tasks], "edge": [t.edge for t in job.tasks],
            "pos": [t.pos for t in job.tasks],
            "vehicle": [self.vehicles[v] if v >= 0 else "" for v in self.task_vehicle],
            "done_at_s": self.done_at, "status": status,
        })
        success = all(s != "timeout" for s in status)
        # as on the grid: a failed episode's makespan is the horizon
        makespan = (float(np.nanmax(self.done_at)) if done.any() else 0.0) if success else job.horizon_s
        return {
            "strategy": job.strategy, "episode": job.episode, "seed": job.seed,
            "n_vehicles": len(self.vehicles), "n_tasks": len(job.tasks),
            "tasks_done": int(done.sum()), "tasks_unreachable": status.count("unreachable"),
            "success": success,
            "makespan_s": makespan, "distance_m": float(distance.sum()),
            "decisions": self.decisions, "collisions": self.collisions, "conflicts": self.conflicts,
            "near_misses": self.ssm_conflicts(), "teleports": self.teleports,
            "fleet_teleports": self.fleet_teleports, "emergency_stops": self.emergency,
            "closures_applied": self.closures_applied, "reroutes": self.reroutes,
            "command_errors": self.command_errors, "fleet_lost": int(self.lost.sum()),
            "missed_stops": self.missed_stops,
            "sumo_s": self.sumo_s, "compute_s": self.controller_s,
            "tasks": tasks, "trajectories": self.trajectories(),
        }
