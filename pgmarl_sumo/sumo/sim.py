"""The simulator adapter: the only module that talks to libsumo (or traci, for sumo-gui).

:class:`Simulator` starts one SUMO simulation, steps it and turns its
subscriptions into plain data (:class:`StepEvents`, :class:`VehicleReading`);
its vehicle, lane and person commands return ``False`` where SUMO refuses
instead of raising. Everything else in the runner works on that plain data,
so a fake with the same methods (see ``tests/fake_sim.py``) drives the
episode loop without SUMO.

libsumo holds one simulation per process: run each simulation in its own
process. libsumo is imported when a simulation starts, never at import time.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import NamedTuple

from pgmarl_sumo.core import heartbeat

#: vehicle attributes read every step through one subscription per fleet vehicle
_VEHICLE_VARS = ("VAR_ROAD_ID", "VAR_LANEPOSITION", "VAR_SPEED", "VAR_POSITION", "VAR_DISTANCE")
#: simulation-wide event lists read every step through one subscription
_EVENT_VARS = ("VAR_DEPARTED_VEHICLES_IDS", "VAR_ARRIVED_VEHICLES_IDS", "VAR_STOP_ENDING_VEHICLES_IDS",
               "VAR_TELEPORT_STARTING_VEHICLES_IDS", "VAR_TELEPORT_ENDING_VEHICLES_IDS",
               "VAR_EMERGENCYSTOPPING_VEHICLES_IDS", "VAR_STOP_STARTING_VEHICLES_IDS")
#: SUMO's value for "no valid reading" (e.g. the position of a teleporting vehicle)
INVALID = -1073741824.0


class StepEvents(NamedTuple):
    """What happened in one simulation step (vehicle ids; a tuple: one is made per step)."""

    departed: tuple[str, ...] = ()
    arrived: tuple[str, ...] = ()
    stops_ended: tuple[str, ...] = ()
    teleports_started: tuple[str, ...] = ()
    teleports_ended: tuple[str, ...] = ()
    emergency_stops: int = 0
    collisions: tuple[tuple[str, str], ...] = ()
    """(collider, victim) pairs."""
    stops_started: tuple[str, ...] = ()


class VehicleReading(NamedTuple):
    """One subscribed vehicle after a step; ``road`` is ``""`` while it teleports (a tuple: one is made
    per vehicle and step)."""

    road: str
    lane_pos: float
    speed: float
    x: float
    y: float
    odometer: float

    @property
    def valid(self) -> bool:
        """Whether the vehicle is on a road (not teleporting)."""
        return bool(self.road) and self.x != INVALID


class Simulator:
    """One SUMO simulation through libsumo, or through traci with ``gui=True`` or ``own_process=True``
    (SUMO in a child process of its own, so several simulations can live in one Python process)."""

    def __init__(self, gui: bool = False, own_process: bool = False) -> None:
        self.gui = gui
        self.own_process = own_process or gui
        self._sim = None
        self.sumo_s = 0.0
        """Wall seconds spent inside ``simulationStep``."""

    # --- lifecycle -----------------------------------------------------------------------
    def start(self, args: list[str]) -> None:
        """Start SUMO with ``args`` (everything after the binary) and subscribe to step events."""
        import sumo
        import traci.constants as tc

        binary = str(Path(sumo.SUMO_HOME) / "bin" / ("sumo-gui" if self.gui else "sumo"))
        if self.own_process:
            import traci

            label = f"pgmarl-{id(self)}"
            traci.start([binary, *args, *(("--start", "--quit-on-end") if self.gui else ())], label=label)
            sim, self._error = traci.getConnection(label), traci.TraCIException
        else:
            import libsumo as sim

            sim.start([binary, *args])
            self._error = sim.TraCIException
        self._sim, self._tc = sim, tc
        self._events = [getattr(tc, name) for name in _EVENT_VARS]
        self._vars = [getattr(tc, name) for name in _VEHICLE_VARS]
        sim.simulation.subscribe(self._events)

    def close(self) -> None:
        """End the simulation (SUMO writes its output files now); idempotent."""
        if self._sim is not None:
            self._sim.close()
            self._sim = None

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- time and state ------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._sim.simulation.getTime()

    def step(self) -> StepEvents:
        """Advance one step; returns its events."""
        t0 = time.perf_counter()
        self._sim.simulationStep()
        self.sumo_s += time.perf_counter() - t0
        heartbeat.beat()
        res = self._sim.simulation.getSubscriptionResults()
        dep, arr, stop, tp_s, tp_e, emerg, stopping = (res[k] for k in self._events)
        crashes = self._sim.simulation.getCollisions()
        return StepEvents(tuple(dep), tuple(arr), tuple(stop), tuple(tp_s), tuple(tp_e), len(emerg),
                          tuple((c.collider, c.victim) for c in crashes) if crashes else (), tuple(stopping))

    def subscribe(self, vehicle: str) -> None:
        """Read ``vehicle`` in :meth:`readings` from now on."""
        self._sim.vehicle.subscribe(vehicle, self._vars)

    def readings(self) -> dict[str, VehicleReading]:
        """The subscribed vehicles still in the simulation."""
        road, pos, speed, xy, odo = self._vars
        out = {}
        for v, r in self._sim.vehicle.getAllSubscriptionResults().items():
            x, y = r[xy]
            out[v] = VehicleReading(r[road], r[pos], r[speed], x, y, r[odo])
        return out

    def route(self, vehicle: str) -> tuple[tuple[str, ...], int]:
        """(route edges, index of the current one)."""
        v = self._sim.vehicle
        return tuple(v.getRoute(vehicle)), v.getRouteIndex(vehicle)

    def has_stops(self, vehicle: str) -> bool:
        return bool(self._sim.vehicle.getStops(vehicle))

    def edge_speeds(self, edges: tuple[str, ...]) -> list[float]:
        """Mean speed (m/s) of the vehicles on each edge in the last step; its speed limit where none was."""
        get = self._sim.edge.getLastStepMeanSpeed
        return [get(e) for e in edges]

    def lane_count(self, edge: str) -> int:
        """Lanes of ``edge`` (0 if it is not an edge)."""
        try:
            return self._sim.edge.getLaneNumber(edge)
        except self._error:
            return 0

    def edge_traffic(self, edge: str) -> tuple[int, float]:
        """(halting vehicles, mean speed m/s) on ``edge`` in the last step; its speed limit where none was."""
        get = self._sim.edge
        return get.getLastStepHaltingNumber(edge), get.getLastStepMeanSpeed(edge)

    def top_speed(self, type_id: str, vehicles: list[str]) -> tuple[float, float]:
        """(``maxSpeed`` of vType ``type_id``, the highest speed factor of ``vehicles``)."""
        v = self._sim.vehicle
        return self._sim.vehicletype.getMaxSpeed(type_id), max(v.getSpeedFactor(x) for x in vehicles)

    def speed_limits(self, edges: list[str]) -> list[float]:
        """The speed limit (m/s) of each edge: its first lane's."""
        return [self._sim.lane.getMaxSpeed(f"{e}_0") for e in edges]

    # --- commands (False where SUMO refuses) -----------------------------------------------
    def _try(self, fn, *args, **kwargs) -> bool:
        try:
            fn(*args, **kwargs)
        except self._error:
            return False
        return True

    def add_fleet_type(self, type_id: str, vclass: str, params: dict[str, str], exists: bool = False) -> None:
        """The fleet's vType: SUMO's default car with ``vclass``, painted yellow (or, with ``exists``,
        a vType the scenario's files define), with ``params`` set."""
        vt = self._sim.vehicletype
        if not exists:
            vt.copy("DEFAULT_VEHTYPE", type_id)
            vt.setVehicleClass(type_id, vclass)
            vt.setColor(type_id, (255, 200, 0, 255))
        for key, value in params.items():
            vt.setParameter(type_id, key, value)

    def add_vehicle(self, vehicle: str, edge: str, pos: float, type_id: str, person_capacity: int) -> bool:
        """Insert ``vehicle`` now at ``pos`` on ``edge``, its route that one edge; False where SUMO
        refuses (e.g. a closure holds every lane of the edge)."""
        self._sim.route.add(f"{vehicle}_start", [edge])
        return self._try(self._sim.vehicle.add, vehicle, f"{vehicle}_start", typeID=type_id, depart="now",
                         departPos=str(pos), departLane="best", personCapacity=person_capacity)

    def set_route(self, vehicle: str, edges: list[str]) -> bool:
        return self._try(self._sim.vehicle.setRoute, vehicle, edges)

    def set_stop(self, vehicle: str, edge: str, pos: float, lane: int, duration: float,
                 park: bool = False) -> bool:
        """A stop of ``duration`` s at ``pos`` on lane ``lane`` of ``edge`` (off the road with ``park``)."""
        return self._try(self._sim.vehicle.setStop, vehicle, edge, pos, lane, duration,
                         flags=1 if park else 0)

    def cancel_next_stop(self, vehicle: str) -> bool:
        return self._try(self._sim.vehicle.replaceStop, vehicle, 0, "")

    def is_stopped(self, vehicle: str) -> bool:
        return self._sim.vehicle.isStopped(vehicle)

    def resume(self, vehicle: str) -> bool:
        return self._try(self._sim.vehicle.resume, vehicle)

    def lane_permissions(self, lane: str) -> tuple[list[str], list[str]]:
        """(allowed, disallowed) vClasses of ``lane``."""
        return list(self._sim.lane.getAllowed(lane)), list(self._sim.lane.getDisallowed(lane))

    def set_lane_allowed(self, lane: str, classes: list[str]) -> None:
        self._sim.lane.setAllowed(lane, classes)

    def set_lane_disallowed(self, lane: str, classes: list[str]) -> None:
        self._sim.lane.setDisallowed(lane, classes)

    def reroute_vehicles_through(self, closed: set[str], skip_prefix: str = "",
                                 only: set[str] | None = None) -> int:
        """Reroute every vehicle (or those in ``only``; never those named ``skip_prefix…``) whose
        remaining route enters an edge of ``closed``; returns how many were rerouted."""
        v, done = self._sim.vehicle, 0
        for vid in (v.getIDList() if only is None else sorted(only)):
            if skip_prefix and vid.startswith(skip_prefix):
                continue
            if closed.intersection(v.getRoute(vid)[v.getRouteIndex(vid) + 1:]) \
                    and self._try(v.rerouteTraveltime, vid):
                done += 1
        return done

    # --- persons (the sumo-taxi peer) -------------------------------------------------------
    def add_ride(self, person: str, edge: str, pos: float, dest: str) -> None:
        """A person waiting at ``pos`` on ``edge`` for a taxi ride to ``dest``."""
        self._sim.person.add(person, edge, pos, depart=self.time)
        self._sim.person.appendDrivingStage(person, dest, lines="taxi")
        self._sim.person.subscribe(person, [self._tc.VAR_VEHICLE])

    def idle_taxis(self) -> int:
        """Fleet taxis with no customer to fetch or carry."""
        return len(self._sim.vehicle.getTaxiFleet(0))

    def riders(self) -> dict[str, str]:
        """Vehicle each subscribed person is in (``""``: none)."""
        key = self._tc.VAR_VEHICLE
        return {p: r.get(key, "") for p, r in self._sim.person.getAllSubscriptionResults().items()}
