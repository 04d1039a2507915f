"""Turns one SUMO episode's events into its record: counters, trajectories, the task table.

Counters: collisions (SUMO collisions involving a fleet vehicle), teleports
and emergency stops network-wide, fleet teleports, fleet conflicts (two
fleet vehicles entering the same edge within ``window_s``), routing
decisions, commands SUMO refused, services a teleport jumped over, stalls
(a vehicle on its way that stood still too long and gave its task back),
the fleet's idle seconds; and each task's waiting and completion times.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.sumo.sim import StepEvents, VehicleReading
from pgmarl_sumo.sumo.sim_outputs import background_time_loss, count_ssm_conflicts
from pgmarl_sumo.sumo.state import FLEET_PREFIX, FleetState, TaskStatus

TRAJECTORY_COLUMNS = ("time_s", "vehicle", "state", "edge", "pos", "x", "y", "speed", "odometer_m")


class Recorder:
    """Counts what happens to the fleet and samples its trajectories."""

    def __init__(self, window_s: float, sample_s: float) -> None:
        self.window_s = window_s
        self.sample_s = sample_s
        self.collisions = self.teleports = self.fleet_teleports = self.emergency_stops = 0
        self.conflicts = self.decisions = self.command_errors = self.missed_stops = self.stalls = 0
        self._last_entry: dict[int, tuple[float, int]] = {}
        self._rows: list[tuple] = []
        self._next_sample = 0.0 if math.isfinite(sample_s) else math.inf
        """SUMO time of the next trajectory sample (never with an infinite ``sample_s``)."""
        self.idle_s = 0.0
        """Vehicle-seconds the fleet spent on the road with no task."""
        self._last_t: float | None = None

    def on_step(self, events: StepEvents, t: float | None = None, idle: int = 0) -> None:
        """A simulation step ended at t with ``idle`` fleet vehicles on the road without a task before it."""
        if t is not None:
            if self._last_t is not None:
                self.idle_s += idle * (t - self._last_t)
            self._last_t = t
        self.emergency_stops += events.emergency_stops
        if events.teleports_started:
            self.teleports += len(events.teleports_started)
            self.fleet_teleports += sum(v.startswith(FLEET_PREFIX) for v in events.teleports_started)
        if events.collisions:
            self.collisions += sum(a.startswith(FLEET_PREFIX) or b.startswith(FLEET_PREFIX)
                                   for a, b in events.collisions)

    def on_entry(self, v: int, arc: int, t: float) -> None:
        """Vehicle v entered ``arc`` at t; a teammate entering it shortly before is a conflict."""
        last = self._last_entry.get(arc)
        if last is not None and last[1] != v and t - last[0] <= self.window_s:
            self.conflicts += 1
        self._last_entry[arc] = (t, v)

    def sample_due(self, t: float) -> bool:
        """Whether :meth:`sample` records at t."""
        return t >= self._next_sample

    def sample(self, t: float, readings: dict[str, VehicleReading], pending: list[str]) -> None:
        """One trajectory row per fleet vehicle, every ``sample_s`` seconds: ``state`` is ``driving``,
        ``stopped``, ``teleporting`` or ``pending`` (not inserted yet); the last two have no position
        (NaN, never SUMO's invalid-value sentinel)."""
        if t < self._next_sample:
            return
        nan = np.nan
        for v, r in readings.items():
            if r.valid:
                state = "driving" if r.speed > 0 else "stopped"
                self._rows.append((t, v, state, r.road, r.lane_pos, r.x, r.y, r.speed, r.odometer))
            else:
                self._rows.append((t, v, "teleporting", "", nan, nan, nan, nan, r.odometer))
        self._rows += [(t, v, "pending", "", nan, nan, nan, nan, 0.0) for v in pending]
        self._next_sample = t + self.sample_s

    def trajectories(self) -> pd.DataFrame:
        return pd.DataFrame(self._rows, columns=list(TRAJECTORY_COLUMNS))

    def result(self, state: FleetState, reachable: np.ndarray, begin_s: float, horizon_s: float,
               odometers: np.ndarray, sumo_dir: Path) -> dict:
        """The episode's record: the ``episodes.csv`` metrics plus its tasks and trajectories.

        A task released at or after the horizon is ``unreleased``; one no execution could reach
        (``reachable`` False) is ``unreachable`` unless done; every other task not done is ``timeout``,
        and the episode fails: its makespan is the horizon (as on the grid). Waiting (release to service
        start) and completion (release to service end) count each reachable task, one not done at the
        horizon. ``done_at_s`` and ``service_start_s`` are SUMO time; the makespan counts from ``begin_s``.
        """
        reachable = np.asarray(reachable, dtype=bool)
        done = state.status == TaskStatus.DONE
        unreleased = state.release_s >= horizon_s
        status = np.where(done, "done", np.where(unreleased, "unreleased",
                                                 np.where(reachable, "timeout", "unreachable"))).tolist()
        tasks = pd.DataFrame({
            "task_id": [t.task_id for t in state.tasks], "edge": [t.edge for t in state.tasks],
            "pos": [t.pos for t in state.tasks],
            "vehicle": [state.vehicles[v] if v >= 0 else "" for v in state.task_vehicle],
            "release_s": state.release_s, "service_start_s": state.service_start,
            "done_at_s": state.done_at, "status": status,
        })
        success = "timeout" not in status
        last = float(np.nanmax(state.done_at)) - begin_s if done.any() else 0.0
        makespan = last if success else horizon_s
        scored = reachable | done
        release = state.release_s[scored]
        end = np.where(done, state.done_at - begin_s, horizon_s)[scored] - release
        wait = np.where(np.isfinite(state.service_start), state.service_start - begin_s,
                        horizon_s)[scored] - release
        return {
            "n_vehicles": state.n, "n_tasks": len(state.tasks),
            "tasks_done": int(done.sum()), "tasks_unreachable": status.count("unreachable"),
            "success": success, "makespan_s": makespan, "distance_m": float(odometers.sum()),
            "wait_mean_s": float(wait.mean()) if wait.size else np.nan,
            "completion_mean_s": float(end.mean()) if end.size else np.nan,
            "completion_p95_s": float(np.percentile(end, 95)) if end.size else np.nan,
            "idle_s": self.idle_s,
            "decisions": self.decisions, "collisions": self.collisions, "conflicts": self.conflicts,
            "near_misses": count_ssm_conflicts(sumo_dir / "ssm.xml"),
            "teleports": self.teleports, "fleet_teleports": self.fleet_teleports,
            "background_teleports": self.teleports - self.fleet_teleports,
            "background_time_loss_s": background_time_loss(sumo_dir / "tripinfo.xml", FLEET_PREFIX),
            "emergency_stops": self.emergency_stops,
            "command_errors": self.command_errors, "fleet_lost": int(state.lost.sum()),
            "missed_stops": self.missed_stops, "stalls": self.stalls,
            "tasks": tasks, "trajectories": self.trajectories(),
        }
