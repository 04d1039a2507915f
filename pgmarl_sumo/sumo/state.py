"""The fleet and its tasks during one SUMO episode, as typed arrays.

Vehicle ``v`` is ``vehicles[v]``; task ``k`` is ``tasks[k]``. Invariants:

- a task is ``FUTURE`` (not released yet: nobody knows of it), ``OPEN`` (no
  vehicle holds it), ``ASSIGNED`` (vehicle ``task_vehicle[k]`` is committed to
  it: ``target[v] == k`` and ``committed[v]``) or ``DONE`` (``done_at[k]`` is
  set); a task never returns to ``FUTURE`` nor leaves ``DONE``;
- a vehicle may target an ``OPEN`` task without being committed to it; the
  commitment rule of the run says when it commits: at dispatch, or when its
  service stop is set (``stop_set[v]``, which implies ``committed[v]``);
- ``lost`` vehicles have left the simulation: no target, not on the road.

Only the methods below change task states, so the invariants hold by
construction; a test checks them after random operation sequences.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.sumo.tasks import Task

_NONE = np.zeros(0, dtype=np.int64)


class TaskStatus(IntEnum):
    OPEN = 0
    ASSIGNED = 1
    DONE = 2
    FUTURE = 3


@dataclass
class FleetState:
    """Where the fleet is and what it is doing.

    Per task (``(m,)``): ``status``, ``task_vehicle``, ``done_at`` and
    ``service_start`` (SUMO time), ``release_s`` (after the begin) and
    ``task_arc``. Per vehicle (``(n,)``): ``target`` (task or -1),
    ``committed`` (keeps its target: no re-dispatch), ``stop_set`` (its
    service stop is set), ``arc`` (the last non-internal arc it was on, -1
    before it departs), ``lane_pos``, ``parked``, ``on_road``, ``on_internal``,
    ``lost``, ``stalled`` (gave its task back after standing still on its
    way; not dispatched until it moves), ``still_since``, and its SUMO route
    as the runner set it: ``routes[v]``, ``route_pos`` (index of the arc it is
    on) and ``route_end`` (the last arc: where it is heading). ``elapsed_s``:
    seconds after the begin, as of the last :meth:`arrive`.
    """

    vehicles: tuple[str, ...]
    tasks: tuple[Task, ...]
    task_arc: np.ndarray

    def __post_init__(self) -> None:
        n, m = len(self.vehicles), len(self.tasks)
        self.index = {vid: i for i, vid in enumerate(self.vehicles)}
        self.task_arc = np.asarray(self.task_arc, dtype=np.int64)
        self.release_s = np.array([t.release_s for t in self.tasks], dtype=np.float64)
        self.status = np.where(self.release_s > 0, TaskStatus.FUTURE, TaskStatus.OPEN).astype(np.int64)
        self.next_release_s = float(self.release_s[self.release_s > 0].min(initial=np.inf))
        """Seconds after the begin of the next release still to come (inf: none)."""
        self.task_vehicle = np.full(m, -1, dtype=np.int64)
        self.done_at = np.full(m, np.nan)
        self.service_start = np.full(m, np.nan)
        self.target, self.arc, self.route_end, self.route_pos = (np.full(n, x, dtype=np.int64)
                                                                 for x in (-1, -1, -1, 0))
        self.committed, self.stop_set, self.parked, self.on_road, self.on_internal, self.lost, \
            self.stalled = (np.zeros(n, dtype=bool) for _ in range(7))
        self.lane_pos = np.zeros(n)
        self.still_since = np.full(n, np.nan)
        self.routes: list[tuple[int, ...]] = [()] * n
        self.elapsed_s = 0.0

    @classmethod
    def create(cls, n_vehicles: int, tasks: tuple[Task, ...], topology: Topology) -> FleetState:
        """Vehicles ``insp0…`` and the tasks located on ``topology``'s arcs."""
        return cls(tuple(f"{FLEET_PREFIX}{i}" for i in range(n_vehicles)), tasks,
                   np.array([topology.arc_index(t.edge) for t in tasks], dtype=np.int64))

    @property
    def n(self) -> int:
        return len(self.vehicles)

    def open_tasks(self) -> np.ndarray:
        return np.flatnonzero(self.status == TaskStatus.OPEN)

    def candidates(self) -> np.ndarray:
        """Vehicles that may get a (new) target: on the road, not committed, not stalled."""
        return np.flatnonzero((self.arc >= 0) & ~self.committed & ~self.lost & ~self.stalled)

    def others(self, v: int) -> np.ndarray:
        """Vehicles other than v that are on the road."""
        mask = self.arc >= 0
        mask[v] = False
        return np.flatnonzero(mask)

    def route_ahead(self, v: int) -> tuple[int, ...]:
        """Arcs of v's route after the one it is on."""
        return self.routes[v][self.route_pos[v] + 1:]

    # --- transitions ------------------------------------------------------------------------
    def arrive(self, elapsed_s: float) -> np.ndarray:
        """The tasks released by ``elapsed_s`` seconds after the begin become open; returns them."""
        self.elapsed_s = elapsed_s
        if elapsed_s < self.next_release_s:  # the common case, checked in every step
            return _NONE
        future = self.status == TaskStatus.FUTURE
        due = np.flatnonzero(future & (self.release_s <= elapsed_s))
        self.status[due] = TaskStatus.OPEN
        future[due] = False
        self.next_release_s = float(self.release_s[future].min(initial=np.inf))
        return due

    def start_service(self, v: int, t: float) -> None:
        """Vehicle v stopped at t; its service begins if the stop is the one at its target."""
        k = self.target[v]
        if k >= 0 and self.stop_set[v] and self.arc[v] == self.task_arc[k]:
            self.service_start[k] = t

    def set_route(self, v: int, arcs: tuple[int, ...]) -> None:
        """SUMO accepted ``arcs`` (starting with the one v is on) as v's route."""
        self.routes[v] = tuple(arcs)
        self.route_pos[v] = 0
        self.route_end[v] = arcs[-1]

    def enter(self, v: int, arc: int) -> None:
        """Vehicle v is on ``arc`` now: its route position moves to the next occurrence of it
        (as SUMO's own route index does; a teleport may skip arcs)."""
        self.arc[v] = arc
        ahead = self.routes[v][self.route_pos[v]:]
        if arc in ahead:
            self.route_pos[v] += ahead.index(arc)

    def commit(self, v: int) -> None:
        """Vehicle v keeps its target from now on."""
        k = self.target[v]
        self.committed[v] = True
        self.status[k] = TaskStatus.ASSIGNED
        self.task_vehicle[k] = v

    def set_stop(self, v: int) -> None:
        """Vehicle v's service stop on its target is set (it commits, if it had not)."""
        self.commit(v)
        self.stop_set[v] = True

    def drop_stop(self, v: int) -> None:
        """Vehicle v's service stop is cancelled; it keeps its (committed) target."""
        self.stop_set[v] = False

    def release(self, v: int) -> None:
        """Vehicle v drops its target; a task it was committed to is open again."""
        k = self.target[v]
        if k >= 0 and self.committed[v]:
            self.status[k] = TaskStatus.OPEN
            self.task_vehicle[k] = -1
            self.service_start[k] = np.nan
        self.committed[v] = self.stop_set[v] = False
        self.target[v] = -1

    def finish(self, v: int, t: float) -> bool:
        """Vehicle v's stop ended at t: its task is done if the stop was its service."""
        k = self.target[v]
        if k < 0 or not self.stop_set[v] or self.arc[v] != self.task_arc[k]:
            return False
        self.status[k] = TaskStatus.DONE
        self.done_at[k] = t
        self.committed[v] = self.stop_set[v] = False
        self.target[v] = -1
        return True

    def lose(self, v: int) -> None:
        """Vehicle v left the simulation."""
        self.release(v)
        self.lost[v] = True
        self.on_road[v] = False
        self.arc[v] = -1


#: fleet vehicle ids are this prefix and an index
FLEET_PREFIX = "insp"
