"""``pgmarl-sumo sweep SWEEP.toml``: a grid of SUMO runs, one executor job per (strategy, episode).

The TOML file names the axes (``[axes]``: scenarios, strategies, seeds,
closures, fleet, tasks, closure_info, weight, demand — the last three may
instead be fixed in ``[options]``), fixed :class:`~pgmarl_sumo.sumo.run.RunConfig`
fields (``[options]``, with ``[options.q]`` / ``[options.rewards]``
sub-tables) and the output folder (``out``); the README's "Sweeps" section is
the schema. Every combination of scenario, seed, closure set, fleet and task
count is a *cell* — one ``RunConfig`` holding all strategies — whose jobs come
from :func:`~pgmarl_sumo.sumo.run.plan_jobs`. The jobs of all cells run in one
:func:`~pgmarl_sumo.executor.run_jobs` call (local processes or Ray), the
output folder being its work folder: each result is saved in
``OUT/results/`` as it finishes, and ``--resume`` skips the finished ones.
The merged report (``OUT/report/``: the files of ``run`` with the axes as
columns) is built from the saved results at the end, or at any time with
``--report``.

Size: the sweep file's schema, its grid of runs and the merged report are one
contract.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import os
import shlex
import sys
import time
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import NoReturn

import pandas as pd

from pgmarl_sumo.closures import Closure, parse_close_option
from pgmarl_sumo.errors import InputError
from pgmarl_sumo.executor import finished, job_key, load_result, open_work, run_jobs
from pgmarl_sumo.outputs import atomic_dir, manifest_of
from pgmarl_sumo.qlearning import QConfig
from pgmarl_sumo.rewards import RewardConfig
from pgmarl_sumo.sumo.run import (
    SUMO_TRAINING,
    JobPlan,
    RunConfig,
    plan_jobs,
    prepare,
    versions,
    write_records,
)
from pgmarl_sumo.sumo.worker import run_job
from pgmarl_sumo.validation import ConfigError

#: ``[axes]`` keys and the RunConfig field each sets.
AXES = {"scenarios": "scenario", "strategies": "strategies", "seeds": "seed", "closures": "closures",
        "fleet": "fleet", "tasks": "tasks", "closure_info": "closure_info", "weight": "weight",
        "demand": "demand"}
#: Axes that ``[options]`` may fix instead (one value), each with the type of its values.
OPTION_AXES = {"closure_info": str, "weight": str, "demand": float}
#: Columns a sweep adds in front of ``run``'s: the cell, its master seed, its closure set, what the platform
#: knew of the closures, the routing weight and the demand scale.
AXIS_COLUMNS = ("cell", "run_seed", "closure_set", "closure_info", "weight", "demand")
_PATHS = ("tasks_file", "policy", "vtype_file")
_NESTED = {"q": QConfig, "rewards": RewardConfig}
NOT_RUN = "not run yet"


@dataclass(frozen=True)
class Cell:
    """One point of the grid: its label, its axis values, its RunConfig."""

    label: str
    run_seed: int
    closure_set: str
    cfg: RunConfig


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    path: Path
    out: Path
    cells: tuple[Cell, ...]
    text_sha256: str


def _fail(path: Path, key: str, problem: str) -> NoReturn:
    raise InputError(f"{path}: {key}: {problem}")


def _shown(value: object) -> str:
    """An axis value in a label: numbers without trailing zeros."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def _list(path: Path, key: str, value: object, kind: type) -> list:
    items = value if isinstance(value, list) else [value]
    if not items or not all(isinstance(v, kind) and not isinstance(v, bool) for v in items):
        _fail(path, key, f"must be a {kind.__name__} or a non-empty list of them, got {value!r}")
    return items


def _scenario(path: Path, name: str) -> Path:
    from sumo_nets import BUNDLED, scenario_path

    if name in BUNDLED:
        return scenario_path(name)
    file = (path.parent / name).resolve()
    if not file.is_file():
        _fail(path, "axes.scenarios", f"{name!r} is neither a bundled scenario ({', '.join(BUNDLED)}) "
              "nor a .sumocfg file")
    return file


def _closures(path: Path, entry: object, scenario: Path, bundled: bool) -> tuple[str, tuple[Closure, ...]]:
    """(label, closures) of one ``axes.closures`` entry."""
    from pgmarl_sumo.sumo.closures import load_closures
    from pgmarl_sumo.sumo.run import default_closures

    if isinstance(entry, list) and all(isinstance(c, str) for c in entry):
        return ",".join(entry) or "none", tuple(parse_close_option(c) for c in entry)
    if entry == "none":
        return "none", ()
    if entry == "default":
        return "default", default_closures(scenario) if bundled else ()
    if isinstance(entry, str):
        file = (path.parent / entry).resolve()
        if not file.is_file():
            _fail(path, "axes.closures", f"{entry!r}: closures file not found")
        return entry, tuple(load_closures(file))
    _fail(path, "axes.closures", f"an entry must be \"default\", \"none\", a file or a list of "
          f"EDGE@BEGIN:END strings, got {entry!r}")


def _options(path: Path, table: dict) -> dict:
    """``[options]`` as RunConfig keyword arguments (paths relative to the sweep file)."""
    names = {f.name for f in fields(RunConfig)} - (set(AXES.values()) - set(OPTION_AXES)) - {"scenario"}
    out: dict = {}
    for key, value in table.items():
        if key not in names:
            hint = f" (an axis: set it in [axes] as {next(a for a, f in AXES.items() if f == key)!r})" \
                if key in AXES.values() else ""
            _fail(path, f"options.{key}", f"unknown key{hint}")
        if key in _NESTED:
            if not isinstance(value, dict):
                _fail(path, f"options.{key}", "must be a table")
            known = {f.name for f in fields(_NESTED[key])}
            for sub in value:
                if sub not in known:
                    _fail(path, f"options.{key}.{sub}", "unknown key")
            base = SUMO_TRAINING if key == "q" else RewardConfig()
            try:
                value = replace(base, **value)
            except (ConfigError, TypeError) as exc:
                _fail(path, f"options.{key}", str(exc))
        elif key in _PATHS and isinstance(value, str):
            value = (path.parent / value).resolve()
        elif key == "sumo_args" and isinstance(value, str):
            value = tuple(shlex.split(value))
        elif key == "depots" and isinstance(value, list):
            value = tuple(tuple(d) if isinstance(d, list) else d for d in value)
        out[key] = value
    if "q" in out and "rewards" not in out:  # one γ, as on the command line
        out["rewards"] = replace(RewardConfig(), gamma=out["q"].gamma)
    return out


def load_sweep(path: str | Path, out: str | Path | None = None) -> Sweep:
    """Parse and check a sweep file (every cell's RunConfig built); ``out`` overrides its ``out``."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        data = tomllib.loads(raw.decode())
    except OSError as exc:
        raise InputError(f"{path}: cannot read the sweep file ({exc.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    for key in data:
        if key not in ("out", "axes", "options"):
            _fail(path, key, "unknown key (valid: out, axes, options)")
    axes = data.get("axes")
    if not isinstance(axes, dict) or "scenarios" not in axes:
        _fail(path, "axes.scenarios", "missing (name at least one scenario)")
    for key in axes:
        if key not in AXES:
            _fail(path, f"axes.{key}", f"unknown key (valid: {', '.join(AXES)})")
    if out is None:
        out = data.get("out", f"runs/sweep-{path.stem}")
        if not isinstance(out, str) or not out:
            _fail(path, "out", f"must be a folder path, got {out!r}")
    if not isinstance(data.get("options", {}), dict):
        _fail(path, "options", "must be a table")
    options = _options(path, data.get("options", {}))
    default = RunConfig(scenario=Path("x"))
    names = _list(path, "axes.scenarios", axes["scenarios"], str)
    seeds = axes.get("seeds", [default.seed])
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            _fail(path, "axes.seeds", f"a count must be at least 1, got {seeds}")
        seeds = list(range(seeds))
    seeds = _list(path, "axes.seeds", seeds, int)
    strategies = tuple(_list(path, "axes.strategies", axes.get("strategies", list(default.strategies)), str))
    closure_entries = axes.get("closures", ["default"])
    if not isinstance(closure_entries, list) or not closure_entries:
        _fail(path, "axes.closures", "must be a non-empty list")
    fleets = _list(path, "axes.fleet", axes.get("fleet", default.fleet), int)
    tasks = _list(path, "axes.tasks", axes.get("tasks", default.tasks), int)
    crossed = {}
    for key, kind in OPTION_AXES.items():
        if key in axes and key in options:
            _fail(path, f"axes.{key}", f"also set in [options]: set {key} in one of the two")
        if key in axes:
            values = axes[key] if isinstance(axes[key], list) else [axes[key]]
            values = [float(v) if kind is float and isinstance(v, int) and not isinstance(v, bool) else v
                      for v in values]
            crossed[key] = _list(path, f"axes.{key}", values, kind)
    from sumo_nets import BUNDLED

    cells = []
    for name in names:
        scenario = _scenario(path, name)
        try:
            sets = [_closures(path, e, scenario, name in BUNDLED) for e in closure_entries]
        except InputError as exc:
            if str(exc).startswith(str(path)):
                raise
            _fail(path, "axes.closures", str(exc))
        for seed, (label, closures), fleet, m, *values in itertools.product(seeds, sets, fleets, tasks,
                                                                             *crossed.values()):
            extra = dict(zip(crossed, values, strict=True))
            try:
                cfg = RunConfig(scenario=scenario, strategies=strategies, seed=seed, closures=closures,
                                fleet=fleet, tasks=m, **options, **extra)
            except ConfigError as exc:
                key = next((f"axes.{a}" for a, f in AXES.items()
                            if f == exc.field and (a in axes or a not in OPTION_AXES)),
                           f"options.{exc.field}")
                _fail(path, key, exc.problem)
            except TypeError as exc:
                _fail(path, "options", str(exc))
            crossing = "".join(f" {k}={_shown(v)}" for k, v in extra.items())
            cells.append(Cell(f"{Path(name).stem} seed={seed} closures={label} N={fleet} M={m}{crossing}",
                              seed, label, cfg))
    if len({c.label for c in cells}) != len(cells):
        _fail(path, "axes", "names the same cell twice")
    return Sweep(path, Path(out), tuple(cells), hashlib.sha256(raw).hexdigest())


def cell_folder(cell: Cell) -> str:
    """The cell's own folder name (rerouters, trained policy): not changed by ``workers``."""
    return job_key("cell", cell.label, replace(cell.cfg, workers=0))


def run_sweep(sweep: Sweep, *, backend: str = "local", address: str | None = None, workers: int = 0,
              resume: bool = False, report_only: bool = False, progress: bool = True) -> SweepReport:
    """Run the sweep's missing jobs (none with ``report_only``) and merge every saved result."""
    wall = time.perf_counter()
    results_dir = sweep.out / "results"
    if report_only and not results_dir.is_dir():
        raise InputError(f"{sweep.out}: no results to report yet; run the sweep first")
    if not (resume or report_only) and results_dir.is_dir() and any(results_dir.iterdir()):
        raise InputError(f"{sweep.out}: holds results of this or another sweep; --resume runs only the "
                         "missing jobs, --report rebuilds the report (or remove the folder)")
    prepared = [prepare(c.cfg) for c in sweep.cells]  # every check before anything is written
    work = open_work(sweep.out, resume=resume or report_only)
    plans = [plan_jobs(p, work, work / "cells" / cell_folder(c), resume=True, progress=progress)
             for c, p in zip(sweep.cells, prepared, strict=True)]
    jobs = [j for p in plans for j in p.jobs]
    keys = [k for p in plans for k in p.keys]
    done = len(finished(work, keys))
    if report_only:
        results = [load_result(work / "results", k) or {"error": NOT_RUN} for k in keys]
    else:
        workers = workers or sweep.cells[0].cfg.workers
        if backend == "local":
            workers = workers or os.cpu_count() or 1
        runner = None
        if backend == "ray":
            from pgmarl_sumo.ray_executor import ray_backend

            runner = ray_backend(address)
        results = run_jobs(run_job, jobs, keys, work, workers=workers, progress=progress, desc="sweep",
                           backend=runner)
    missing = sum(r.get("error") == NOT_RUN for r in results)
    report = SweepReport.merge(sweep, plans, results)
    report.manifest["jobs"] = {"total": len(keys), "resumed": done, "run": len(keys) - done - missing,
                               "missing": missing}
    report.manifest["backend"] = None if report_only else backend
    report.manifest["timing"]["wall_s"] = time.perf_counter() - wall
    return report


@dataclass
class SweepReport:
    """The merged tables of every cell (``run``'s, with :data:`AXIS_COLUMNS` in front)."""

    episodes: pd.DataFrame
    timing: pd.DataFrame
    tasks: pd.DataFrame
    trajectories: pd.DataFrame
    closures: pd.DataFrame
    manifest: dict
    errors: list[str]

    @classmethod
    def merge(cls, sweep: Sweep, plans: list[JobPlan], results: list[dict]) -> SweepReport:
        """Collect each cell's results with :meth:`JobPlan.report` and stack them."""
        tables: dict[str, list[pd.DataFrame]] = {k: [] for k in ("episodes", "timing", "tasks",
                                                                 "trajectories", "closures")}
        errors, cells, at = [], [], 0
        sums = {"sumo_s": 0.0, "controller_s": 0.0, "train_s": 0.0}
        for cell, plan in zip(sweep.cells, plans, strict=True):
            part = plan.report(results[at:at + len(plan.jobs)])
            at += len(plan.jobs)
            axes = {"cell": cell.label, "run_seed": cell.run_seed, "closure_set": cell.closure_set,
                    **{k: getattr(cell.cfg, k) for k in OPTION_AXES}}
            for name, frames in tables.items():
                frame = getattr(part, name)
                if len(frame):
                    frames.append(frame.assign(**axes)[[*AXIS_COLUMNS, *frame.columns]])
            errors += [f"{cell.label}: {e}" for e in part.errors]
            for k in sums:
                sums[k] += part.manifest["timing"][k]
            cells.append({**axes, "config": part.manifest["config"], "episodes": part.manifest["episodes"]})
        merged = {k: pd.concat(v, ignore_index=True) if v else pd.DataFrame(columns=list(AXIS_COLUMNS))
                  for k, v in tables.items()}
        job_s = float(pd.to_numeric(merged["timing"].get("wall_s"), errors="coerce").sum()) \
            if len(merged["timing"]) else 0.0
        manifest = manifest_of("sweep", sweep_file=str(sweep.path), sweep_sha256=sweep.text_sha256,
                               cells=cells, versions=versions(), errors=errors,
                               timing={**sums, "job_s": job_s})
        return cls(merged["episodes"], merged["timing"], merged["tasks"], merged["trajectories"],
                   merged["closures"], manifest, errors)

    def summary(self) -> str:
        """``summary.md``: per scenario, the strategies' table; then the failed jobs."""
        from analysis.markdown import strategy_table

        jobs = self.manifest["jobs"]
        lines = [f"# Sweep {Path(self.manifest['sweep_file']).name}", "",
                 f"{len(self.manifest['cells'])} cell(s), {jobs['total']} job(s): {jobs['run']} run now, "
                 f"{jobs['resumed']} from earlier runs, {jobs['missing']} not run yet.", ""]
        timed = self.episodes.merge(self.timing, on=[*AXIS_COLUMNS, "strategy", "episode"], how="left")
        varied = [c for c in OPTION_AXES if c in timed and timed[c].nunique() > 1]
        for key, part in timed.groupby(["scenario", *varied], sort=False):
            settings = ", ".join(f"{c} {_shown(v)}" for c, v in zip(varied, key[1:], strict=True))
            lines += [f"## {key[0]}" + (f" ({settings})" if settings else ""), "",
                      strategy_table(part, ["makespan_s", "distance_m", "conflicts", "collisions",
                                            "teleports"]), ""]
        if self.errors:
            lines += ["## Failed jobs", ""] + [f"- {e}" for e in self.errors] + [""]
        t = self.manifest["timing"]
        lines.append(f"Wall time {t['wall_s']:.1f} s; the jobs' own time {t['job_s']:.1f} s (summed over "
                     f"workers), inside SUMO {t['sumo_s']:.1f} s, training {t['train_s']:.1f} s.")
        return "\n".join(lines) + "\n"

    def save(self, out: str | Path) -> Path:
        """Write the report folder atomically; returns it."""
        out = Path(out)
        with atomic_dir(out, self.manifest) as tmp:
            write_records(self, tmp)
            (tmp / "summary.md").write_text(self.summary())
        return out


def _sweep(args: argparse.Namespace) -> int:
    if args.workers < 0:
        raise InputError(f"--workers: must be at least 0, got {args.workers}")
    if args.address and args.backend != "ray":
        raise InputError("--address: only with --backend ray")
    if args.backend == "ray":
        from pgmarl_sumo.ray_executor import require_ray

        require_ray()
    sweep = load_sweep(args.file, args.out)
    report = run_sweep(sweep, backend=args.backend, address=args.address, workers=args.workers,
                       resume=args.resume, report_only=args.report, progress=not args.quiet)
    out = report.save(sweep.out / "report")
    for line in report.errors:
        if not line.endswith(NOT_RUN):
            print(f"pgmarl-sumo: job failed: {line}", file=sys.stderr)
    jobs = report.manifest["jobs"]
    print(f"wrote {out} ({jobs['total']} jobs: {jobs['run']} run, {jobs['resumed']} resumed, "
          f"{jobs['missing']} missing)")
    failed = len(report.errors) - jobs["missing"]
    return 1 if failed else 0


def register_cli(subparsers) -> None:
    """Add the ``sweep`` subcommand to the ``pgmarl-sumo`` parser."""
    p = subparsers.add_parser("sweep", help="a scenario x strategy x seed x closures grid, resumable",
                              epilog="OUT/results/ holds one result per finished job; OUT/report/ the "
                              "merged report. See the README's Sweeps section for the file's schema.")
    p.add_argument("file", type=Path, help="the sweep's TOML file")
    p.add_argument("--report", action="store_true",
                   help="only (re)build OUT/report/ from the results saved so far")
    p.add_argument("--resume", action="store_true",
                   help="continue in an existing OUT, skipping finished jobs")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local worker processes (default) or Ray tasks (pip install \"pgmarl-sumo[ray]\")")
    p.add_argument("--address", help="a running Ray cluster's address (ray start --head prints it)")
    p.add_argument("--workers", type=int, default=0,
                   help="jobs at a time (default: options.workers, else one per core; Ray: the "
                   "cluster's CPUs)")
    p.add_argument("--out", type=Path, help="output folder (default: the file's out)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)

