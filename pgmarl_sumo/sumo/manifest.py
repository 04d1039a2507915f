"""What a ``run`` folder's ``manifest.json`` records to repeat the run, and how it is read back.

Besides the configuration (every ``RunConfig`` field), the manifest holds the
command line, the UTC time, the package version and git commit, the sha256 of
every input file (the scenario's cfg, net, route and additional files, the
tasks file, the policy, the fleet's vType file), per episode the SUMO seed,
depots and tasks, every closure with its source (the scenario's own rerouters
included) and each job's SUMO command line. :func:`config_from_manifest`
rebuilds the ``RunConfig``: ``pgmarl-sumo run --from-manifest OUT/manifest.json``
repeats the run, and with the same inputs gives byte-identical result files.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import subprocess
import sys
from dataclasses import asdict, fields
from pathlib import Path

from pgmarl_sumo.closures import Closure, ClosureSchedule
from pgmarl_sumo.errors import InputError
from pgmarl_sumo.qlearning import QConfig
from pgmarl_sumo.rewards import RewardConfig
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


def config_from_manifest(path: str | Path):
    """The ``RunConfig`` a run's ``manifest.json`` recorded; one-line errors name the file."""
    from pgmarl_sumo.sumo.run import RunConfig

    path = Path(path)
    try:
        data = json.loads(path.read_text())["config"]
        known = {f.name for f in fields(RunConfig)}
        unknown = set(data) - known
        if unknown:
            raise InputError(f"{path}: config: unknown field {sorted(unknown)[0]!r}")
        data["q"] = QConfig(**data["q"])
        data["rewards"] = RewardConfig(**data["rewards"])
        data["closures"] = tuple(Closure(**c) for c in data["closures"])
        data["depots"] = tuple(tuple(d) for d in data["depots"])
        for key in ("strategies", "sumo_args"):
            data[key] = tuple(data[key])
        return RunConfig(**data)
    except FileNotFoundError:
        raise InputError(f"{path}: manifest not found") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a run manifest ({type(exc).__name__}: {exc})") from None
