"""One (strategy, episode) of a SUMO run as plain data, and the SUMO command line it runs."""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.jobkeys import KEYED_WHEN_SET, keyed_unless
from pgmarl_sumo.sumo.sim_outputs import output_args
from pgmarl_sumo.sumo.state import FLEET_PREFIX
from pgmarl_sumo.sumo.tasks import Task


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
    """Simulated seconds after ``begin_s`` before remaining tasks time out."""
    begin_s: float = 0.0
    """SUMO time the episode starts at (the scenario's ``begin``, or ``--begin``)."""
    policy_file: str | None = None
    vclass: str = "delivery"
    vtype: str | None = None
    """The fleet's vType id when a vType file defines it (default: SUMO's default car of ``vclass``)."""
    decision_window_s: float = 10.0
    sample_s: float = 1.0
    out_dir: str = "."
    gui: bool = False
    taxi_dispatch: str = "greedy"
    commit: str = "late"
    stall_s: float = 300.0
    """A vehicle on its way standing still this long gives its task back."""
    demand: float = 1.0
    """Scale of the scenario's background traffic (SUMO's ``--scale``)."""
    closure_info: str = "global"
    """What the platform knows of closures (:class:`~pgmarl_sumo.sumo.knowledge.ClosureInfo`)."""
    weight: str = "length"
    """Routing weight of dispatch, planners and the broadcast potential: ``length`` or ``traveltime``."""
    switch_margin: float = field(default=0.0, metadata=KEYED_WHEN_SET)
    """Dispatch keeps a vehicle on its task unless another assignment saves more than this fraction."""
    ties: str = field(default="held", metadata=keyed_unless("solver"))
    """Among equally good assignments dispatch keeps the held tasks (``held``) or takes the solver's pick."""
    extra_args: tuple[str, ...] = field(default=())
    additional_files: tuple[str, ...] = ()
    """Replaces the scenario's additional files when given (its own plus the closure rerouters)."""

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
