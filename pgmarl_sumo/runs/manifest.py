"""What a ``run`` folder's ``manifest.json`` records to repeat the run, and how it is read back.

Besides the configuration (every ``RunConfig`` field), the manifest holds the
command line, the UTC time, the package version and git commit, the sha256 of
every input file (the scenario's cfg, net, route and additional files, the
tasks file, the policy, the fleet's vType file), per episode the SUMO seed,
depots and tasks, every closure with its source (the scenario's own rerouters
included) and each job's SUMO command line. :func:`pgmarl_sumo.runs.sumo_run.config_from_manifest`
rebuilds the ``RunConfig``: ``pgmarl-sumo run --from-manifest OUT/manifest.json``
repeats the run, and with the same inputs gives byte-identical result files.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

from pgmarl_sumo.core.closures import ClosureSchedule
from pgmarl_sumo.sumo.adapter import config_files, net_file_of
from pgmarl_sumo.sumo.job import Job, sumo_command


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def git_commit() -> str | None:
    """The commit of the package's checkout, if it is one."""
    try:
        done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def input_files(cfg) -> list[Path]:
    """Every file the run read."""
    scenario = Path(cfg.scenario)
    files = [scenario, net_file_of(scenario), *config_files(scenario, "route-files"),
             *config_files(scenario, "additional-files")]
    files += [Path(p) for p in (cfg.tasks_file, cfg.policy, cfg.vtype_file) if p is not None]
    return files


def reproduction(cfg, jobs: list[Job], runtime: ClosureSchedule, static: ClosureSchedule) -> dict:
    """The manifest entries that let a run be repeated and checked."""
    plans = {j.episode: j for j in jobs}
    return {
        "argv": sys.argv,
        "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "inputs": {str(p): sha256(p) for p in input_files(cfg) if Path(p).exists()},
        "episodes": [{"episode": e, "sumo_seed": j.seed, "depots": [list(d) for d in j.depots],
                      "tasks": [asdict(t) for t in j.tasks]} for e, j in plans.items()],
        "closures": runtime.records() + static.records(),
        "sumo_commands": {f"{j.strategy}-{j.episode}": ["sumo", *sumo_command(j)] for j in jobs},
    }
