"""What a ``run`` folder's ``manifest.json`` records to repeat the run, and how it is read back.

Besides the configuration (every ``RunConfig`` field), the manifest holds the
command line, the UTC time, the package version and git commit, every input
file (the scenario's cfg, net, route and additional files, the tasks file, the
policy, the fleet's vType file, closure files) with its role, sha256, absolute
path and — once saved — its path relative to the run folder, per episode the
SUMO seed, depots and tasks, every closure with its source (the scenario's own
rerouters included) and each job's SUMO command line. :func:`input_path` finds an
input again from wherever the folder is now, so ``replay`` and ``pgmarl-sumo run
--from-manifest OUT/manifest.json`` work from any directory and after the folder
moves; with the same inputs the run gives byte-identical result files.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import subprocess
import sys
import warnings
from dataclasses import asdict
from pathlib import Path

from pgmarl_sumo.core.closures import ClosureSchedule
from pgmarl_sumo.core.errors import InputError, InputWarning
from pgmarl_sumo.sumo.adapter import config_files, net_file_of
from pgmarl_sumo.sumo.job import Job, sumo_command
from pgmarl_sumo.sumo_nets import BUNDLED, scenario_path

#: The ``RunConfig`` fields that name an input file: each is also the file's role in ``inputs``.
PATH_FIELDS: tuple[str, ...] = ("scenario", "tasks_file", "vtype_file", "policy")


def sha256(path: Path) -> str:
    """The sha256 of a regular file, read in blocks."""
    with Path(path).open("rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def git_commit() -> str | None:
    """The commit of the package's checkout, if it is one."""
    try:
        done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def input_files(cfg) -> list[tuple[str, Path]]:
    """Every file the run read, with its role (a :data:`PATH_FIELDS` name, ``net``, ``route``,
    ``additional`` or ``closures``)."""
    scenario = Path(cfg.scenario)
    files = [("scenario", scenario), ("net", net_file_of(scenario)),
             *(("route", p) for p in config_files(scenario, "route-files")),
             *(("additional", p) for p in config_files(scenario, "additional-files"))]
    files += [(role, Path(getattr(cfg, role))) for role in PATH_FIELDS[1:] if getattr(cfg, role) is not None]
    files += [("closures", Path(s)) for s in dict.fromkeys(c.source for c in cfg.closures)
              if Path(s).suffix in (".csv", ".xml") and Path(s).is_file()]
    return files


def _bundled(path: Path) -> str | None:
    """The bundled scenario's name if ``path`` is its ``.sumocfg``."""
    return next((n for n in BUNDLED if scenario_path(n).resolve() == path.resolve()), None)


def input_records(cfg) -> list[dict]:
    """``inputs`` of the manifest: role, absolute path and sha256 of every input file there is, and
    the name of a bundled scenario (found in any install)."""
    out = []
    for role, path in input_files(cfg):
        if path.is_file():
            entry = {"role": role, "absolute": str(path.resolve()), "sha256": sha256(path)}
            if role == "scenario" and (name := _bundled(path)):
                entry["bundled"] = name
            out.append(entry)
    return out


def portable(manifest: dict, folder: Path) -> dict:
    """``manifest`` with each input's ``path`` relative to ``folder``, where it is written."""
    base = Path(folder).resolve()
    return {**manifest, "inputs": [{**e, "path": os.path.relpath(e["absolute"], base)}
                                   for e in manifest.get("inputs", [])]}


def input_path(manifest_file: Path, manifest: dict, role: str, recorded: str | Path) -> Path:
    """Where the input ``role`` (recorded in the config as ``recorded``) is now: a bundled scenario by
    its name, else its path relative to the manifest's folder, else its absolute path as recorded,
    else ``recorded`` itself (a manifest from before relative paths). A file whose sha256 differs
    from the recorded one gets an :class:`InputWarning`; a file found nowhere an :class:`InputError`."""
    entries = manifest.get("inputs")
    entry = next((e for e in entries if e.get("role") == role), None) if isinstance(entries, list) else None
    if entry is None:
        return Path(recorded)
    if entry.get("bundled") in BUNDLED:
        found = scenario_path(entry["bundled"])
    else:
        tries = [Path(manifest_file).parent / entry["path"]] if "path" in entry else []
        found = next((p for p in [*tries, Path(entry["absolute"])] if p.is_file()), None)
        if found is None:
            where = entry.get("path", entry["absolute"])
            raise InputError(f"{manifest_file}: {role} {where}: not found beside the run folder nor at "
                             f"{entry['absolute']}")
    now, then = sha256(found), str(entry.get("sha256"))
    if now != then:
        warnings.warn(InputWarning(f"{manifest_file}: {role} {found} has changed since the run "
                                   f"(sha256 {now[:12]}…, recorded {then[:12]}…)"), stacklevel=2)
    return found


def reproduction(cfg, jobs: list[Job], runtime: ClosureSchedule, static: ClosureSchedule) -> dict:
    """The manifest entries that let a run be repeated and checked."""
    plans = {j.episode: j for j in jobs}
    return {
        "argv": sys.argv,
        "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "inputs": input_records(cfg),
        "episodes": [{"episode": e, "sumo_seed": j.seed, "depots": [list(d) for d in j.depots],
                      "tasks": [asdict(t) for t in j.tasks]} for e, j in plans.items()],
        "closures": runtime.records() + static.records(),
        "sumo_commands": {f"{j.strategy}-{j.episode}": ["sumo", *sumo_command(j)] for j in jobs},
    }
