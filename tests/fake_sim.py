"""A fake of :class:`pgmarl_sumo.sumo.sim.Simulator` over a lattice network, for tests without SUMO.

Vehicles drive their routes at a constant speed, one step per second, and
cross junctions instantly (no internal edges). A stop holds a vehicle at its
position for its duration; a parking stop until it is resumed. A vehicle
waits at the end of its edge while the next one is closed (every lane
disallowing ``all``) and leaves the simulation at the end of its route.
SUMO's refusals are modelled where the runner relies on them: a route must
start on the vehicle's edge and follow connections; a stop must lie ahead on
the route.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix

from pgmarl_sumo.grid.maps import GridMap
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.sim import StepEvents, VehicleReading

BLOCK_M = 100.0


def lattice_network(rows: list[str]) -> SumoNetwork:
    """A SumoNetwork of ``BLOCK_M``-metre blocks on the lattice of an ASCII map (every turn allowed,
    U-turns included)."""
    topo = GridMap(rows).topology
    topo.xy *= BLOCK_M
    topo.arc_length = topo.arc_length * BLOCK_M
    into = topo.arc_src[None, :] == topo.arc_dst[:, None]
    successors = csr_matrix(into.astype(np.int8))
    turn_ok = topo.dir_arc[topo.arc_dst] >= 0
    lanes = {a: (f"{a}_0",) for a in topo.arc_ids}
    return SumoNetwork(topology=topo, net_file=None, vclass="delivery", lanes=lanes,
                       lane_arc={f"{a}_0": (i, 0) for i, a in enumerate(topo.arc_ids)},
                       successors=successors, turn_ok=turn_ok, ignored_ids=frozenset(),
                       speed_limit=np.full(topo.n_arcs, 10.0))


@dataclass
class _Vehicle:
    route: list[str]
    index: int = 0
    pos: float = 0.0
    odometer: float = 0.0
    stops: list[list] = field(default_factory=list)  # [edge, pos, remaining, park]
    stopped: bool = False
    speed: float = 0.0


class FakeSim:
    """The Simulator interface over ``network`` (ids as in the network)."""

    def __init__(self, network: SumoNetwork, speed: float = 10.0) -> None:
        self.net = network
        self.topo = network.topology
        self.speed = speed
        self.time = 0.0
        self.step_length = 1.0
        self.sumo_s = 0.0
        self.vehicles: dict[str, _Vehicle] = {}
        self.subscribed: set[str] = set()
        self.disallowed: dict[str, list[str]] = {}
        self.edge_speed: dict[str, float] = {}
        """Mean speed :meth:`edge_speeds` reports per edge (default: the speed limit)."""
        self.entries: list[tuple[float, str, str]] = []
        """(time, vehicle, edge) of every edge entry."""
        self._departing: list[str] = []

    # lifecycle
    def start(self, args: list[str]) -> None:
        self.args = args

    def close(self) -> None:
        pass

    def __enter__(self) -> FakeSim:
        return self

    def __exit__(self, *exc) -> None:
        pass

    # helpers
    def _length(self, edge: str) -> float:
        return float(self.topo.arc_length[self.topo.arc_index(edge)])

    def _closed(self, edge: str) -> bool:
        return "all" in self.disallowed.get(f"{edge}_0", [])

    def _connected(self, a: str, b: str) -> bool:
        return self.topo.arc_index(b) in self.net.next_arcs(self.topo.arc_index(a))

    # time and state
    def step(self) -> StepEvents:
        t0 = time.perf_counter()
        try:
            return self._step()
        finally:
            self.sumo_s += time.perf_counter() - t0

    def _step(self) -> StepEvents:
        self.time += self.step_length
        departed, self._departing = tuple(self._departing), []
        arrived, ended, started = [], [], []
        for vid, veh in list(self.vehicles.items()):
            if veh.stopped:
                stop = veh.stops[0]
                stop[2] -= self.step_length
                if stop[2] <= 0:
                    veh.stops.pop(0)
                    veh.stopped = False
                    ended.append(vid)
                continue
            before = veh.odometer
            left = self.speed * self.step_length
            while left > 0:
                edge = veh.route[veh.index]
                stop = veh.stops[0] if veh.stops else None
                if stop is not None and stop[0] == edge and veh.pos <= stop[1] <= veh.pos + left:
                    veh.odometer += stop[1] - veh.pos
                    veh.pos, veh.stopped, left = stop[1], True, 0.0
                    started.append(vid)
                    break
                room = self._length(edge) - veh.pos
                if left < room:
                    veh.pos += left
                    veh.odometer += left
                    break
                if veh.index + 1 == len(veh.route):
                    arrived.append(vid)
                    break
                nxt = veh.route[veh.index + 1]
                if self._closed(nxt):
                    veh.odometer += room
                    veh.pos = self._length(edge)
                    break
                veh.odometer += room
                left -= room
                veh.index, veh.pos = veh.index + 1, 0.0
                self.entries.append((self.time, vid, nxt))
            veh.speed = (veh.odometer - before) / self.step_length
        for vid in arrived:
            del self.vehicles[vid]
            self.subscribed.discard(vid)
        return StepEvents(departed=departed, arrived=tuple(arrived), stops_ended=tuple(ended),
                          stops_started=tuple(started))

    def subscribe(self, vehicle: str) -> None:
        self.subscribed.add(vehicle)

    def readings(self) -> dict[str, VehicleReading]:
        out = {}
        for vid in sorted(self.subscribed):
            veh = self.vehicles[vid]
            a = self.topo.arc_index(veh.route[veh.index])
            p, q = self.topo.xy[self.topo.arc_src[a]], self.topo.xy[self.topo.arc_dst[a]]
            x, y = p + (q - p) * veh.pos / self._length(veh.route[veh.index])
            out[vid] = VehicleReading(veh.route[veh.index], veh.pos, 0.0 if veh.stopped else veh.speed,
                                      float(x), float(y), veh.odometer)
        return out

    def route(self, vehicle: str) -> tuple[tuple[str, ...], int]:
        veh = self.vehicles[vehicle]
        return tuple(veh.route), veh.index

    def has_stops(self, vehicle: str) -> bool:
        return bool(self.vehicles[vehicle].stops)

    def edge_speeds(self, edges: tuple[str, ...]) -> list[float]:
        return [self.edge_speed.get(e, float(self.net.speed_limit[self.topo.arc_index(e)])) for e in edges]

    def top_speed(self, type_id: str, vehicles: list[str]) -> tuple[float, float]:
        return self.speed, 1.0

    def lane_count(self, edge: str) -> int:
        return 1 if edge in self.net.lanes else 0

    # commands
    def add_fleet_type(self, type_id: str, vclass: str, params: dict[str, str], exists: bool = False) -> None:
        pass

    def add_vehicle(self, vehicle: str, edge: str, pos: float, type_id: str, person_capacity: int) -> bool:
        if self._closed(edge):
            return False
        self.vehicles[vehicle] = _Vehicle([edge], pos=pos)
        self._departing.append(vehicle)
        return True

    def set_route(self, vehicle: str, edges: list[str]) -> bool:
        veh = self.vehicles[vehicle]
        if not edges or edges[0] != veh.route[veh.index] \
                or not all(self._connected(a, b) for a, b in zip(edges, edges[1:], strict=False)):
            return False
        veh.route, veh.index = list(edges), 0
        return True

    def set_stop(self, vehicle: str, edge: str, pos: float, lane: int, duration: float,
                 park: bool = False) -> bool:
        veh = self.vehicles[vehicle]
        ahead = veh.route[veh.index:]
        if edge not in ahead or (ahead.index(edge) == 0 and pos < veh.pos and edge not in ahead[1:]):
            return False
        veh.stops.append([edge, pos, duration, park])
        return True

    def cancel_next_stop(self, vehicle: str) -> bool:
        veh = self.vehicles[vehicle]
        if not veh.stops:
            return False
        veh.stops.pop(0)
        veh.stopped = False
        return True

    def is_stopped(self, vehicle: str) -> bool:
        return self.vehicles[vehicle].stopped

    def resume(self, vehicle: str) -> bool:
        return self.cancel_next_stop(vehicle) if self.vehicles[vehicle].stopped else False

    def lane_permissions(self, lane: str) -> tuple[list[str], list[str]]:
        return [], list(self.disallowed.get(lane, []))

    def set_lane_allowed(self, lane: str, classes: list[str]) -> None:
        self.disallowed[lane] = []

    def set_lane_disallowed(self, lane: str, classes: list[str]) -> None:
        self.disallowed[lane] = list(classes)

    def reroute_vehicles_through(self, closed: set[str], skip_prefix: str = "",
                                 only: set[str] | None = None) -> int:
        return 0
