"""One (strategy, episode) of a SUMO run as plain data, the settings it shares with its run, and the SUMO
command line it runs."""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Literal

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.jobkeys import KEYED_WHEN_SET, keyed_unless
from pgmarl_sumo.core.validation import POSITIVE_TIME, Range, check_fields, fail
from pgmarl_sumo.sumo.adapter import config_files
from pgmarl_sumo.sumo.knowledge import ClosureInfo
from pgmarl_sumo.sumo.sim_outputs import output_args
from pgmarl_sumo.sumo.state import FLEET_PREFIX
from pgmarl_sumo.sumo.tasks import Task

#: Least seconds a SUMO job may go without progress (a simulated step) before it counts as hung: the
#: start of SUMO on a large network and the reading of an episode's outputs take no step.
MIN_JOB_TIMEOUT_S = 600.0


def default_job_timeout(horizon_s: float) -> float:
    """The default job timeout of episodes with this horizon: ``max(600, horizon_s)`` seconds without a
    simulated step (a step of a healthy episode takes milliseconds)."""
    return max(MIN_JOB_TIMEOUT_S, horizon_s)


@dataclass(frozen=True, kw_only=True)
class EpisodeSettings:
    """How every episode of a run is played: the settings :class:`~pgmarl_sumo.sumo.config.RunConfig`
    and each :class:`Job` share (each field is defined here once)."""

    horizon_s: float = 1800.0
    """Simulated seconds after the scenario's begin before remaining tasks time out."""
    decision_window_s: float = 10.0
    """Two fleet vehicles entering one edge within this window is a conflict."""
    gui: bool = False
    """Open sumo-gui through traci (needs a display; runs one job at a time)."""
    taxi_dispatch: Literal["greedy", "greedyClosest", "greedyShared", "routeExtension"] = "greedy"
    """``device.taxi.dispatch-algorithm`` of the ``sumo-taxi`` strategy."""
    commit: Literal["late", "dispatch"] = "late"
    """When a vehicle keeps its task, the same for every strategy: ``late`` (it may be re-assigned
    until its service stop is set, on the edge before the task edge) or ``dispatch`` (once assigned)."""
    stall_s: float = 300.0
    """A fleet vehicle on its way that stands still this long (s) gives its task back to the dispatcher."""
    demand: float = 1.0
    """Scale of the scenario's background traffic: SUMO's ``--scale`` (3: three times the vehicles)."""
    closure_info: str = "global"
    """What the platform knows of closures: ``global`` (every change at once), ``delayed:SECONDS`` (each
    start and end that long after it) or ``local[:SECONDS]`` (a start once a fleet vehicle reaches the
    junction before the closed edge, broadcast SECONDS later; an end SECONDS after it)."""
    weight: Literal["length", "traveltime"] = "length"
    """Routing weight of dispatch, the planners and the broadcast potential: edge ``length``, or
    ``traveltime`` from live edge speeds in SUMO (free-flow where no vehicle is; updated every minute)."""
    # out of the repr, which names a sweep's cell folders (the policy files in one are keyed with it)
    switch_margin: float = field(default=0.0, repr=False, metadata=KEYED_WHEN_SET)
    """A switching cost for the Hungarian dispatch under late commitment: a vehicle's route cost to the
    task it holds counts (1 - margin) times, so it keeps the task unless another assignment saves more
    (0: no switching cost)."""
    ties: Literal["held", "solver"] = field(default="held", repr=False, metadata=keyed_unless("solver"))
    """What the Hungarian dispatch does among equally good assignments: keep the tasks vehicles hold
    (``held``), or take whatever the solver returns (``solver``, under which tasks swap back and forth
    between vehicles at every dispatch)."""
    objective: Literal["makespan", "completion"] = field(default="makespan", repr=False,
                                                         metadata=KEYED_WHEN_SET)
    """What the ``vrp`` planner minimises: the ``makespan`` (when its last planned task ends) or the mean
    ``completion`` time of the tasks (release to service end)."""
    vrp_effort: int = field(default=20, repr=False, metadata=KEYED_WHEN_SET)
    """The ``vrp`` solver's search per solve, deterministic for a seed: PyVRP iterations per bisection
    probe (makespan) or OR-Tools solutions (completion)."""
    value_weight_s: float = field(default=0.0, repr=False, metadata=KEYED_WHEN_SET)
    """What the plan of ``vrp-value-weighted-sN`` and ``vrp-potential-sN`` pays, in seconds of completion,
    per unit of the learned value it gives up where it leaves a vehicle (set on tuning episodes:
    ``examples/tune-value-weight.toml``)."""
    vrp_time_limit_s: float = field(default=2.0, repr=False, metadata=KEYED_WHEN_SET)
    """Wall-clock safety limit of a ``vrp`` solve (s); a solve it stops is counted in
    ``planner_timeouts``, and its plan depends on the machine's speed."""

    def __post_init__(self) -> None:
        check_fields(self, horizon_s=POSITIVE_TIME, decision_window_s=POSITIVE_TIME, stall_s=POSITIVE_TIME,
                     demand=Range(0.0, 100.0), switch_margin=Range(0.0, 0.99), vrp_effort=Range(1, 100_000),
                     vrp_time_limit_s=POSITIVE_TIME, value_weight_s=Range(0.0, 1e6))
        try:
            ClosureInfo.parse(self.closure_info)
        except ValueError as exc:
            fail(self, "closure_info", str(exc))

    def settings(self) -> EpisodeSettings:
        """These settings alone (of a RunConfig or a Job)."""
        return EpisodeSettings(**{f.name: getattr(self, f.name) for f in fields(EpisodeSettings)})


@dataclass(frozen=True, kw_only=True)
class Job(EpisodeSettings):
    """Everything one worker needs; plain data so it crosses a spawn boundary."""

    strategy: str
    episode: int
    seed: int
    sumocfg: str
    tasks: tuple[Task, ...]
    depots: tuple[tuple[str, float], ...]
    closures: tuple[Closure, ...]
    static_closures: tuple[Closure, ...]
    begin_s: float = 0.0
    """SUMO time the episode starts at (the scenario's ``begin``, or ``--begin``)."""
    policy_file: str | None = None
    vclass: str = "delivery"
    vtype: str | None = None
    """The fleet's vType id when a vType file defines it (default: SUMO's default car of ``vclass``)."""
    sample_s: float = 1.0
    out_dir: str = "."
    extra_args: tuple[str, ...] = field(default=())
    additional_files: tuple[str, ...] = ()
    """Replaces the scenario's additional files when given (its own plus the closure rerouters)."""
    history: tuple[Task, ...] = field(default=(), repr=False, metadata=KEYED_WHEN_SET)
    """The training episodes' requests (:mod:`pgmarl_sumo.sumo.history`) for a strategy that uses history
    (``vrp-centroids``, ``vrp-value-sN``); empty for every other."""
    arrivals: str = field(default="none", repr=False, metadata=KEYED_WHEN_SET)
    hotspots: str = field(default="none", repr=False, metadata=KEYED_WHEN_SET)
    """The run's ``--arrivals`` and ``--hotspots`` for a strategy told the true arrival process
    (``vrp-sampled``); ``none`` for every other."""

    def input_files(self) -> list[list[str]]:
        """The files this job reads, in groups whose layout must be kept where they travel (a backend
        without a shared file system): the ``.sumocfg`` with the network, route and additional files it
        names, then each of ``additional_files`` and the policy file on its own. Paths as the job names
        them (files that those files name, a rerouter's ``file=``, are not followed)."""
        named = [str(f) for option in ("net-file", "route-files", "additional-files")
                 for f in config_files(self.sumocfg, option)]
        alone = [*self.additional_files, *((self.policy_file,) if self.policy_file else ())]
        return [[self.sumocfg, *named], *([f] for f in alone)]

    def relocated(self, paths: Mapping[str, str], out_dir: str) -> Job:
        """This job reading its files at ``paths[file]`` (every file of :meth:`input_files` that is a
        field of the job) and writing into ``out_dir``."""
        return replace(self, sumocfg=paths[self.sumocfg], out_dir=out_dir,
                       additional_files=tuple(paths[f] for f in self.additional_files),
                       policy_file=paths[self.policy_file] if self.policy_file else None)

    @property
    def fleet(self) -> tuple[str, ...]:
        """The fleet's vehicle ids."""
        return tuple(f"{FLEET_PREFIX}{i}" for i in range(len(self.depots)))

    @property
    def end_s(self) -> float:
        """SUMO time of the horizon."""
        return self.begin_s + self.horizon_s

    @property
    def sumo_dir(self) -> Path:
        """Where SUMO writes this job's own outputs (:mod:`pgmarl_sumo.sumo.sim_outputs`).

        SUMO reads an output name holding ``:`` as ``host:port``, so a folder whose path holds one
        (a user's ``--out``) is reached through a link without one in the temporary folder, which
        :func:`pgmarl_sumo.sumo.worker.run_job` makes for the job's run and removes after it.
        """
        path = Path(self.out_dir).resolve()
        if ":" not in str(path):
            return path
        digest = hashlib.sha256(str(path).encode()).hexdigest()[:16]
        return Path(tempfile.gettempdir()) / f"pgmarl-sumo-{digest}"


def sumo_command(job: Job) -> list[str]:
    """SUMO's options for a job: the scenario, the seed, safety checks and SUMO's own outputs."""
    return [
        "-c", job.sumocfg, "--seed", str(job.seed),
        "--collision.action", "warn", "--collision.check-junctions", "true",
        *output_args(job.sumo_dir, job.fleet), "--duration-log.statistics", "false",
        "--no-warnings", "true", "--no-step-log", "true",
        "--duration-log.disable", "true", "--ignore-route-errors", "true",
        "--begin", f"{job.begin_s:g}", "--end", f"{job.begin_s + job.horizon_s + 1:g}",
        *(("--additional-files", ",".join(job.additional_files)) if job.additional_files else ()),
        *(("--scale", f"{job.demand:g}") if job.demand != 1.0 else ()),
        *job.extra_args,
    ]


#: Seconds between two dispatches of SUMO's taxi device (``sumo-taxi``).
TAXI_DISPATCH_PERIOD_S = 5


def taxi_args(job: Job, fleet: tuple[str, ...]) -> list[str]:
    """The options ``sumo-taxi`` adds to :func:`sumo_command`: the fleet as taxis of SUMO's dispatcher."""
    return ["--device.taxi.explicit", ",".join(fleet), "--device.taxi.vclasses", job.vclass,
            "--device.taxi.dispatch-algorithm", job.taxi_dispatch,
            "--device.taxi.dispatch-period", str(TAXI_DISPATCH_PERIOD_S),
            "--device.taxi.idle-algorithm", "stop"]
