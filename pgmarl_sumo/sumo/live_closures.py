"""Closures while SUMO runs: lane permissions, the Topology mask and background rerouting.

A runtime closure sets the lanes it names (every lane of an edge, or one
lane) to ``disallow all`` and restores their own permissions when it ends.
The scenario's static closures (its rerouter files) are enforced by SUMO
itself and only enter the Topology mask. Each change that alters the mask
reroutes the background vehicles whose remaining route enters a closed edge,
and while a runtime closure holds, every background vehicle that departs
with a closed edge in its route is rerouted as it departs (without this,
traffic inserted later waits at the closure and teleports). Fleet vehicles
are never rerouted by SUMO: their routes are their controller's.

SUMO and the true mask (:attr:`LiveClosures.truth`) follow the schedules; the
network's own mask is what the platform knows of them
(:mod:`pgmarl_sumo.sumo.knowledge`), the same under ``global`` closure info.
"""

from __future__ import annotations

import math

import numpy as np

from pgmarl_sumo.core.closures import ClosureSchedule, ScheduleCursor
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.knowledge import GLOBAL, ClosureInfo, ClosureKnowledge
from pgmarl_sumo.sumo.sim import Simulator
from pgmarl_sumo.sumo.state import FLEET_PREFIX


class LiveClosures:
    """Keeps SUMO's permissions and the true closure mask in step with the schedules, and the network's
    mask with what the platform knows."""

    def __init__(self, sim: Simulator, network: SumoNetwork, runtime: ClosureSchedule,
                 static: ClosureSchedule, info: ClosureInfo = GLOBAL) -> None:
        self.sim = sim
        self.knowledge = ClosureKnowledge(info, network)
        self.truth = self.knowledge.truth
        """The network whose closure mask is the schedules' (``network`` itself under ``global``)."""
        self._runtime = ScheduleCursor(runtime.resolve(network))
        """The runtime targets closed in SUMO."""
        self.schedule = runtime + static
        """Every closure of the episode, runtime and the scenario's own (what scoring judges by)."""
        self._schedules = ScheduleCursor(self.schedule.resolve(self.truth))
        """The true closure mask."""
        self.change_times = runtime.change_times().tolist()
        self._next = 0
        """Index of the first change time not applied yet."""
        self.applied = 0
        """Runtime closures that started."""
        self.reroutes = 0
        """Background vehicles rerouted around a closure change."""
        self._saved: dict[str, list[tuple[str, tuple[list[str], list[str]]]]] = {}
        self._closed: set[str] | None = None
        self.started = np.zeros(0, dtype=np.int64)
        """Arcs a closure closed at the last application (what vehicles heading into their junctions see)."""

    @property
    def closed_targets(self) -> frozenset[str]:
        """Edges and lanes the runtime schedule closes now (at the last change applied)."""
        return frozenset(self._saved)

    def _lanes_of(self, target: str) -> list[str]:
        """The lanes a closure target names: every lane of an edge, or the lane itself."""
        n = self.sim.lane_count(target)
        return [f"{target}_{i}" for i in range(n)] if n else [target]

    def apply(self, t: float, initial: bool = False, fleet_arcs: np.ndarray | None = None) -> bool:
        """Make SUMO's permissions and the true mask match the schedules at t (when a change is due), and
        the network's mask what the platform knows then; returns whether the network's mask changed.

        When the true mask changes, background vehicles are rerouted (except at
        the initial application, whose closures the platform knows at once), and
        the fleet vehicles on ``fleet_arcs`` see at once the closed exits of the
        junctions they are heading into (under ``local`` they report them).
        """
        changed = self._apply_truth(t, initial) if initial or self._truth_due(t) else np.zeros(0, dtype=int)
        self.started = changed[self.truth.topology.closed[changed]]
        if initial:
            self.knowledge.start()
        else:
            self.knowledge.changed(t, changed)
            if self.started.size and fleet_arcs is not None:
                self.knowledge.sighted(t, fleet_arcs)
        learned = self.knowledge.update(t)
        return learned or (self.knowledge.exact and changed.size > 0)

    def _apply_truth(self, t: float, initial: bool) -> np.ndarray:
        """The schedules at t into SUMO and the true mask; returns the arcs whose true state changed."""
        while self._next < len(self.change_times) and self.change_times[self._next] <= t:
            self._next += 1
        closed, opened = self._runtime.advance(t)
        for target in closed:
            saved = self._saved[target] = []
            for lane in self._lanes_of(target):
                saved.append((lane, self.sim.lane_permissions(lane)))
                self.sim.set_lane_disallowed(lane, ["all"])
            self.applied += 1
        for target in opened:
            for lane, (allowed, disallowed) in self._saved.pop(target):
                if allowed:
                    self.sim.set_lane_allowed(lane, allowed)
                else:
                    self.sim.set_lane_disallowed(lane, disallowed)
        self._schedules.advance(t)
        changed = self.truth.topology.set_closed(self._schedules.mask)
        self._closed = None
        if changed.size and not initial:
            self.reroutes += self.sim.reroute_vehicles_through(self._closed_edges(), skip_prefix=FLEET_PREFIX)
        return changed

    def on_departed(self, vehicles: tuple[str, ...]) -> None:
        """Reroute background vehicles that just departed with a closed edge in their route."""
        if self._saved and vehicles:
            background = {v for v in vehicles if not v.startswith(FLEET_PREFIX)}
            self.reroutes += self.sim.reroute_vehicles_through(self._closed_edges(), only=background)

    def _closed_edges(self) -> set[str]:
        """The edges closed now and the targets held closed (kept until the truth changes)."""
        if self._closed is None:
            topo = self.truth.topology
            self._closed = {topo.arc_ids[a] for a in np.flatnonzero(topo.closed)} | set(self._saved)
        return self._closed

    def _truth_due(self, t: float) -> bool:
        return self._next < len(self.change_times) and self.change_times[self._next] <= t

    def due(self, t: float) -> bool:
        """Whether a runtime change not applied yet, or news of one, is due at or before t (events fire
        at the first step at or after their time, whatever the step length)."""
        return self.next_change() <= t

    def next_change(self) -> float:
        """Time of the next runtime change not applied yet, or of news of one (inf if none)."""
        truth = self.change_times[self._next] if self._next < len(self.change_times) else math.inf
        return min(truth, self.knowledge.next_change())
