"""``pgmarl-sumo sweep SWEEP.toml``: a grid of SUMO runs, one executor job per (strategy, episode).

The TOML file names the axes (``[axes]``: scenarios, strategies, seeds, closures and
:data:`SCALAR_AXES`), fixed :class:`~pgmarl_sumo.sumo.config.RunConfig` fields
(``[options]``), optional ``[[rows]]`` (labelled strategies with options of their
own) and ``out``; ``docs/sweeps.md`` is the schema. Every combination of scenario,
closure set and scalar axes is a *setting*; at one seed its rows with the same
options form a *cell* (one ``RunConfig``) whose jobs come from
:func:`~pgmarl_sumo.runs.sumo_run.plan_jobs`. Rows of one setting run on the same
episodes and are compared pairwise. All cells' jobs run in one
:func:`~pgmarl_sumo.runs.executor.run_jobs` call, the output folder its work folder,
so ``--resume`` skips finished jobs; the merged report is built from the saved
results at the end, or at any time with ``--report``.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import math
import os
import time
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import NoReturn

import numpy as np
import pandas as pd

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.jobkeys import job_key
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.registry import STRATEGIES
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.validation import ConfigError, read_limited
from pgmarl_sumo.runs.executor import finished, load_result, open_work, run_jobs
from pgmarl_sumo.runs.outputs import atomic_dir, manifest_of, output_lock, remove_stale_temporaries
from pgmarl_sumo.runs.sumo_run import JobPlan, plan_jobs, versions, write_records
from pgmarl_sumo.sumo.config import SUMO_TRAINING, RunConfig, prepare
from pgmarl_sumo.sumo.job import default_job_timeout
from pgmarl_sumo.sumo.rerouters import closure_source
from pgmarl_sumo.sumo.sumo_options import split_sumo_args
from pgmarl_sumo.sumo.worker import run_job

#: ``[axes]`` keys of one value or a list of them, each the RunConfig field of the same name.
SCALAR_AXES = ("fleet", "tasks", "commit", "closure_info", "weight", "demand")
#: ``[axes]`` keys and the RunConfig field each sets.
AXES = {"scenarios": "scenario", "strategies": "strategies", "seeds": "seed", "closures": "closures",
        **{a: a for a in SCALAR_AXES}}
#: Columns a sweep adds in front of ``run``'s: the setting, the cell, its master seed, its closure set,
#: and the scalar axes that are not columns of ``run``'s tables already.
AXIS_COLUMNS = ("setting", "cell", "run_seed", "closure_set", "commit", "closure_info", "weight", "demand")
_PATHS = ("tasks_file", "policy", "vtype_file")
#: RunConfig fields that shape the episodes drawn: the same for every row of a setting
_EPISODE_FIELDS = ("fleet", "tasks", "tasks_file", "depots", "service_s", "arrivals", "hotspots")
_NESTED = {"q": QConfig, "rewards": RewardConfig}
NOT_RUN = "not run yet"
#: Most values one axis may list (seeds given as a count included).
MAX_AXIS_VALUES = 1000
#: Most cells (RunConfigs) a sweep may have: the product of its axes and row groups.
MAX_CELLS = 10_000
#: Most jobs a sweep may have: its cells times their strategies times their episodes.
MAX_JOBS = 100_000


@dataclass(frozen=True)
class Cell:
    """One RunConfig of the grid: its labels, its axis values, and each strategy's row label."""

    label: str
    setting: str
    """The axis values without the seed: cells of one setting share their episodes per seed."""
    run_seed: int
    closure_set: str
    cfg: RunConfig
    rows: tuple[tuple[str, str], ...] = ()
    """(strategy, row label) where ``[[rows]]`` name them (the label replaces the strategy)."""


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


def _list(path: Path, key: str, value: object, kind: type | tuple[type, ...]) -> list:
    """``value`` as a non-empty list of ``kind`` (one value or a list of at most :data:`MAX_AXIS_VALUES`)."""
    items = value if isinstance(value, list) else [value]
    if len(items) > MAX_AXIS_VALUES:
        _fail(path, key, f"lists {len(items)} values (at most {MAX_AXIS_VALUES})")
    if not items or not all(isinstance(v, kind) and not isinstance(v, bool) for v in items):
        names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        _fail(path, key, f"must be a {names} or a non-empty list of them, got {value!r}")
    return items


def _scenario(path: Path, name: str) -> Path:
    from pgmarl_sumo.sumo_nets import BUNDLED, scenario_path

    if name in BUNDLED:
        return scenario_path(name)
    file = (path.parent / name).resolve()
    if not file.is_file():
        _fail(path, "axes.scenarios", f"{name!r} is neither a bundled scenario ({', '.join(BUNDLED)}) "
              "nor a .sumocfg file")
    return file


def _closures(path: Path, entry: object) -> tuple[str, tuple[Closure, ...] | None]:
    """(label, closures) of one ``axes.closures`` entry: ``run``'s closure sources (None: each scenario's
    example schedule), files relative to the sweep file."""
    if not (isinstance(entry, str) or isinstance(entry, list) and all(isinstance(c, str) for c in entry)):
        _fail(path, "axes.closures", f"an entry must be \"default\", \"none\", a file or a list of "
              f"EDGE@BEGIN:END strings, got {entry!r}")
    label = entry if isinstance(entry, str) else ",".join(entry) or "none"
    try:
        return label, closure_source(entry, base=path.parent.resolve())
    except InputError as exc:
        _fail(path, "axes.closures", str(exc))


def _options(path: Path, table: dict, axes: dict, where: str = "options") -> dict:
    """``[options]`` (or a row's ``options``) as RunConfig keyword arguments (paths relative to the
    sweep file); a field the file makes an axis is refused."""
    names = {f.name for f in fields(RunConfig)} - {"scenario", "strategies"}
    out: dict = {}
    for key, value in table.items():
        axis = next((a for a, f in AXES.items() if f == key), None)
        if key not in names or axis in axes or axis in ("seeds", "closures"):
            hint = f" (an axis: set it in [axes] as {axis!r})" if axis else ""
            _fail(path, f"{where}.{key}", f"unknown key{hint}")
        if key in _NESTED:
            if not isinstance(value, dict):
                _fail(path, f"{where}.{key}", "must be a table")
            known = {f.name for f in fields(_NESTED[key])}
            for sub in value:
                if sub not in known:
                    _fail(path, f"{where}.{key}.{sub}", "unknown key")
            base = SUMO_TRAINING if key == "q" else RewardConfig()
            try:
                value = replace(base, **value)
            except (ConfigError, TypeError) as exc:
                _fail(path, f"{where}.{key}", str(exc))
        elif key in _PATHS and isinstance(value, str):
            value = (path.parent / value).resolve()
        elif key == "sumo_args" and isinstance(value, str):
            try:
                value = split_sumo_args(value)
            except ValueError as exc:
                _fail(path, f"{where}.{key}", str(exc))
        elif key == "depots" and isinstance(value, list):
            value = tuple(tuple(d) if isinstance(d, list) else d for d in value)
        out[key] = value
    if "q" in out and "rewards" not in out:  # one γ, as on the command line
        out["rewards"] = replace(RewardConfig(), gamma=out["q"].gamma)
    return out


def _axis_values(path: Path, axes: dict, key: str, default: RunConfig) -> list:
    """The values of a scalar axis (its RunConfig default when the file does not set it)."""
    value = getattr(default, key)
    kind = (int, float) if isinstance(value, float) else type(value)
    return _list(path, f"axes.{key}", axes.get(key, value), kind)


def _rows(path: Path, data: dict, axes: dict) -> list[tuple[str, str, dict]]:
    """``[[rows]]`` as (label, strategy, RunConfig options of the row)."""
    rows = data["rows"]
    if "strategies" in axes:
        _fail(path, "rows", "name strategies in [[rows]] or in axes.strategies, not both")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        _fail(path, "rows", "must be a non-empty array of tables ([[rows]])")
    out, labels = [], set()
    for i, row in enumerate(rows):
        for key in row:
            if key not in ("label", "strategy", "options"):
                _fail(path, f"rows[{i}].{key}", "unknown key (valid: label, strategy, options)")
        strategy = row.get("strategy")
        if not isinstance(strategy, str):
            _fail(path, f"rows[{i}].strategy", "missing (a strategy of run)")
        label = row.get("label", strategy)
        if not isinstance(label, str) or not label or label in labels:
            _fail(path, f"rows[{i}].label", f"must be a new non-empty string, got {label!r}")
        labels.add(label)
        if not isinstance(row.get("options", {}), dict):
            _fail(path, f"rows[{i}].options", "must be a table")
        for key in row.get("options", {}):
            if key in _EPISODE_FIELDS:
                _fail(path, f"rows[{i}].options.{key}", "shapes the episodes every row is compared on: "
                      "set it in [options] or [axes]")
        out.append((label, strategy, _options(path, row.get("options", {}), axes, f"rows[{i}].options")))
    return out


def load_sweep(path: str | Path, out: str | Path | None = None) -> Sweep:
    """Parse and check a sweep file (every cell's RunConfig built); ``out`` overrides its ``out``."""
    path = Path(path)
    raw = read_limited(path, "sweep file")
    try:
        data = tomllib.loads(raw.decode())
    except RecursionError:
        raise InputError(f"{path}: not valid TOML (nested too deeply)") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    for key in data:
        if key not in ("out", "axes", "options", "rows"):
            _fail(path, key, "unknown key (valid: out, axes, options, rows)")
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
    options = _options(path, data.get("options", {}), axes)
    default = RunConfig()
    names = _list(path, "axes.scenarios", axes["scenarios"], str)
    seeds = axes.get("seeds", [default.seed])
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if not 1 <= seeds <= MAX_AXIS_VALUES:
            _fail(path, "axes.seeds", f"a count must be 1 to {MAX_AXIS_VALUES}, got {seeds}")
        seeds = list(range(seeds))
    seeds = _list(path, "axes.seeds", seeds, int)
    if "rows" in data:
        rows = _rows(path, data, axes)
    else:
        strategies = _list(path, "axes.strategies", axes.get("strategies", list(default.strategies)), str)
        rows = [(s, s, {}) for s in strategies]
    # rows with the same options share a cell (a RunConfig); the label replaces the strategy
    groups: dict[str, list[tuple[str, str, dict]]] = {}
    for row in rows:
        groups.setdefault(repr(sorted(row[2].items())), []).append(row)
    closure_entries = axes.get("closures", ["default"])
    if not isinstance(closure_entries, list) or not closure_entries:
        _fail(path, "axes.closures", "must be a non-empty list")
    if len(closure_entries) > MAX_AXIS_VALUES:
        _fail(path, "axes.closures", f"lists {len(closure_entries)} values (at most {MAX_AXIS_VALUES})")
    scalars = {a: [options[a]] if a in options else _axis_values(path, axes, a, default) for a in SCALAR_AXES}
    shown = [a for a in SCALAR_AXES if a in axes and a not in ("fleet", "tasks")]
    _check_size(path, len(names) * len(seeds) * len(closure_entries) * math.prod(map(len, scalars.values())),
                groups, options.get("episodes", default.episodes))

    sets = [_closures(path, e) for e in closure_entries]
    cells = []
    for name in names:
        scenario = _scenario(path, name)
        for seed, (label, closures), *values in itertools.product(seeds, sets, *scalars.values()):
            point = dict(zip(scalars, values, strict=True))
            extra = "".join(f" {a}={_shown(point[a])}" for a in shown)
            where = f"closures={label} N={point['fleet']} M={point['tasks']}{extra}"
            for g, group in enumerate(groups.values()):
                row = f"rows[{[r[0] for r in rows].index(group[0][0])}].options"
                cfg = _run_config(path, axes, row, group[0][2], scenario=scenario,
                                  strategies=tuple(r[1] for r in group), seed=seed, closures=closures,
                                  **{**point, **options, **group[0][2]})
                if len(set(cfg.strategies)) < len(cfg.strategies):
                    _fail(path, "rows", f"two rows run {cfg.strategies} with the same options")
                cell = f"{Path(name).stem} seed={seed} {where}" + (f" rows={g}" if len(groups) > 1 else "")
                cells.append(Cell(cell, f"{Path(name).stem} {where}", seed, label, cfg,
                                  tuple((r[1], r[0]) for r in group if r[0] != r[1])))
    if len({c.label for c in cells}) != len(cells):
        _fail(path, "axes", "names the same cell twice")
    return Sweep(path, Path(out), tuple(cells), hashlib.sha256(raw).hexdigest())


def _check_size(path: Path, settings: int, groups: dict[str, list], episodes: object) -> None:
    """Refuse a grid past :data:`MAX_CELLS` cells or :data:`MAX_JOBS` jobs before any cell is built."""
    cells = settings * len(groups)
    if cells > MAX_CELLS:
        _fail(path, "axes", f"the grid has {cells:,} cells (its axes and row groups multiplied; at most "
              f"{MAX_CELLS:,})")
    counts = [g[0][2].get("episodes", episodes) for g in groups.values()]
    if not all(isinstance(n, int) and not isinstance(n, bool) for n in counts):
        return  # a bad count is RunConfig's to refuse
    jobs = settings * sum(len(g) * n for g, n in zip(groups.values(), counts, strict=True))
    if jobs > MAX_JOBS:
        _fail(path, "axes", f"the grid has {jobs:,} jobs (cells x strategies x episodes; at most "
              f"{MAX_JOBS:,})")


def _run_config(path: Path, axes: dict, row: str, row_options: dict, **kw) -> RunConfig:
    """``RunConfig(**kw)``, its refusal named by the sweep file's key (``row``: the row's options key)."""
    try:
        return RunConfig(**kw)
    except ConfigError as exc:
        axis = next((a for a, f in AXES.items() if f == exc.field), None)
        key = f"{row}.{exc.field}" if exc.field in row_options else f"axes.{axis}" if axis in axes \
            or axis in ("scenarios", "strategies", "seeds", "closures") else f"options.{exc.field}"
        _fail(path, key, exc.problem)
    except TypeError as exc:
        _fail(path, "options", str(exc))


def cell_folder(cell: Cell) -> str:
    """The cell's own folder name (rerouters, trained policy): not changed by ``workers``."""
    return job_key("cell", cell.label, replace(cell.cfg, workers=0))


def run_sweep(sweep: Sweep, *, backend: str = "local", address: str | None = None, workers: int = 0,
              resume: bool = False, report_only: bool = False, progress: bool = True,
              job_timeout: float | None = None) -> SweepReport:
    """Run the sweep's missing jobs (none with ``report_only``) and merge every saved result; a job that
    makes no progress for ``job_timeout`` seconds (None: the default of the longest horizon,
    :func:`~pgmarl_sumo.sumo.job.default_job_timeout`) counts as one whose worker died. The sweep owns
    its output folder while it runs (:func:`~pgmarl_sumo.runs.outputs.output_lock`); a report alone may be
    built while another process runs the sweep."""
    with contextlib.nullcontext() if report_only else output_lock(sweep.out):
        if not report_only:
            remove_stale_temporaries(sweep.out / "report")
        wall = time.perf_counter()
        results_dir = sweep.out / "results"
        if report_only and not results_dir.is_dir():
            raise InputError(f"{sweep.out}: no results to report yet; run the sweep first")
        if not (resume or report_only) and results_dir.is_dir() and any(results_dir.iterdir()):
            raise InputError(f"{sweep.out}: holds results of this or another sweep; --resume runs only the "
                             "missing jobs, --report rebuilds the report (or remove the folder)")
        prepared = [prepare(c.cfg) for c in sweep.cells]  # every check before anything is written
        work = open_work(sweep.out, resume=resume or report_only)
        plans = [plan_jobs(p, work, work / "cells" / cell_folder(c), resume=True, progress=progress,
                           train=not report_only) for c, p in zip(sweep.cells, prepared, strict=True)]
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
                from pgmarl_sumo.runs.ray_executor import ray_backend

                runner = ray_backend(address)
            timeout = job_timeout or default_job_timeout(max(c.cfg.horizon_s for c in sweep.cells))
            results = run_jobs(run_job, jobs, keys, work, workers=workers, progress=progress, desc="sweep",
                               backend=runner, job_timeout=timeout)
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
    learned: tuple[str, ...] = ()
    """Row labels driven by a trained policy (the registry's learned strategies)."""

    @classmethod
    def merge(cls, sweep: Sweep, plans: list[JobPlan], results: list[dict]) -> SweepReport:
        """Collect each cell's results with :meth:`JobPlan.report` and stack them."""
        tables: dict[str, list[pd.DataFrame]] = {k: [] for k in ("episodes", "timing", "tasks",
                                                                 "trajectories", "closures")}
        errors, cells, at, learned = [], [], 0, set()
        sums = {"sumo_s": 0.0, "controller_s": 0.0, "train_s": 0.0}
        for cell, plan in zip(sweep.cells, plans, strict=True):
            part = plan.report(results[at:at + len(plan.jobs)])
            at += len(plan.jobs)
            axes = {"setting": cell.setting, "cell": cell.label, "run_seed": cell.run_seed,
                    "closure_set": cell.closure_set, **{k: getattr(cell.cfg, k) for k in AXIS_COLUMNS[4:]}}
            labels = dict(cell.rows)
            learned.update(labels.get(s, s) for s in cell.cfg.strategies if STRATEGIES[s].learned)
            for name, frames in tables.items():
                frame = getattr(part, name)
                if len(frame) and "strategy" in frame:
                    frame = frame.assign(strategy=frame["strategy"].replace(labels))
                if len(frame):
                    frames.append(frame.assign(**axes)[[*AXIS_COLUMNS, *frame.columns]])
            errors += [f"{cell.label}: {e}" for e in part.errors]
            for k in sums:
                sums[k] += part.manifest["timing"][k]
            cells.append({**axes, "rows": labels, "config": part.manifest["config"],
                          "episodes": part.manifest["episodes"]})
        merged = {k: pd.concat(v, ignore_index=True) if v else pd.DataFrame(columns=list(AXIS_COLUMNS))
                  for k, v in tables.items()}
        job_s = float(pd.to_numeric(merged["timing"].get("wall_s"), errors="coerce").sum()) \
            if len(merged["timing"]) else 0.0
        manifest = manifest_of("sweep", sweep_file=str(sweep.path), sweep_sha256=sweep.text_sha256,
                               cells=cells, versions=versions(), errors=errors,
                               timing={**sums, "job_s": job_s})
        return cls(merged["episodes"], merged["timing"], merged["tasks"], merged["trajectories"],
                   merged["closures"], manifest, errors, tuple(sorted(learned)))

    def summary(self) -> str:
        """``summary.md``: per setting, the rows' table; the learned rows' verdicts; the failed jobs."""
        from pgmarl_sumo.analysis.markdown import strategy_table

        jobs = self.manifest["jobs"]
        lines = [f"# Sweep {Path(self.manifest['sweep_file']).name}", "",
                 f"{len(self.manifest['cells'])} cell(s), {jobs['total']} job(s): {jobs['run']} run now, "
                 f"{jobs['resumed']} from earlier runs, {jobs['missing']} not run yet.", ""]
        lines += self.overview()
        timed = self.episodes.merge(self.timing, on=[*AXIS_COLUMNS, "strategy", "episode"], how="left")
        columns = ["makespan_s", "distance_m", "conflicts", "collisions", "teleports", "fleet_lost"]
        for setting, part in timed.groupby("setting", sort=False):
            waiting = part.error.fillna("") == NOT_RUN
            lines += [f"## {setting}", ""]
            if not waiting.all():
                lines += [strategy_table(part[~waiting], columns, label=str), ""]
            if waiting.any():
                lines += [f"{int(waiting.sum())} of its {len(part)} jobs not run yet.", ""]
        if self.learned:
            lines += self.verdicts()
        failed = [e for e in self.errors if not e.endswith(NOT_RUN)]
        if failed:
            lines += ["## Failed jobs", ""] + [f"- {e}" for e in failed] + [""]
        t = self.manifest["timing"]
        lines.append(f"Wall time {t['wall_s']:.1f} s; the jobs' own time {t['job_s']:.1f} s (summed over "
                     f"workers), inside SUMO {t['sumo_s']:.1f} s, training {t['train_s']:.1f} s.")
        return "\n".join(lines) + "\n"

    def overview(self) -> list[str]:
        """The ``summary.md`` section of mean makespans, per scenario: rows × settings."""
        from pgmarl_sumo.analysis.markdown import table

        ran = self.episodes[self.episodes.error.fillna("") != NOT_RUN]
        if ran.empty:
            return []
        lines = ["## Mean makespan at a glance", "",
                 "Seconds, over the episodes each row finished (finished / run). A row that fails the "
                 "hardest episodes looks faster than it is here; the verdicts below count a failed episode "
                 "at the horizon.", ""]
        for scenario, part in ran.groupby("scenario", sort=False):
            settings = list(part.setting.drop_duplicates())
            cut = os.path.commonprefix(settings).rfind(" ") + 1 if len(settings) > 1 else 0
            done = part.success.fillna(False).astype(bool)
            by = part.assign(done=done, finished=part.makespan_s.where(done)).groupby(
                ["strategy", "setting"], sort=False)
            cells = (by.finished.mean().map(lambda m: "–" if np.isnan(m) else f"{m:.0f}") + " ("
                     + by.done.sum().astype(str) + "/" + by.size().astype(str) + ")")
            grid = cells.unstack("setting").reindex(index=part.strategy.unique(), columns=settings)
            grid.columns = [s[cut:] for s in settings]
            lines += [f"### {scenario}", "", table(grid.rename_axis("row").reset_index()), ""]
        return lines

    def verdict_table(self, threshold: float = 1.0) -> pd.DataFrame:
        """Per setting and learned row: its paired makespan ratios to every other non-learned row, and the
        toughest of them (the highest primary geometric-mean ratio) with the verdict of
        :func:`~pgmarl_sumo.analysis.paired.verdict` (``threshold``: the bound "beats" needs)."""
        from pgmarl_sumo.analysis.paired import paired_comparison, verdict

        ok = self.episodes[self.episodes.error.fillna("") == ""]
        ok = ok.assign(pair=ok.run_seed.astype(str) + ":" + ok.episode.astype(str))
        rows = []
        for setting, part in ok.groupby("setting", sort=False):
            names = list(part.strategy.drop_duplicates())
            for row in (n for n in names if n in self.learned):
                others = [n for n in names if n not in self.learned]
                tables = {o: paired_comparison(part[part.strategy.isin([row, o])], "makespan_s", o,
                                               pair_on="pair") for o in others}
                if not tables:
                    continue
                worst = max(tables, key=lambda o: tables[o].at[row, "ratio_gmean"]
                            if tables[o].at[row, "n_paired"] else np.inf)
                r = tables[worst].loc[row]
                rows.append({"setting": setting, "row": row, "toughest": worst, "n_paired": int(r.n_paired),
                             "ratio": r.ratio_gmean, "low": r.ratio_low, "high": r.ratio_high,
                             "wins": int(r.wins), "ties": int(r.ties), "losses": int(r.losses),
                             "n_both_finished": int(r.n_both_finished), "censored": r.censored_gmean,
                             "censored_low": r.censored_low, "censored_high": r.censored_high,
                             "success": r.success,
                             "toughest_success": tables[worst].success.get(worst, np.nan),
                             "only_it_failed": int(r.only_it_failed),
                             "only_toughest_failed": int(r.only_reference_failed),
                             "verdict": verdict(r, threshold)})
        return pd.DataFrame(rows)

    def verdicts(self) -> list[str]:
        """The ``summary.md`` section of :meth:`verdict_table`."""
        table = self.verdict_table()
        lines = ["## Learned rows against the toughest other row, per setting", "",
                 "Per setting, each learned row's makespan over every other (non-learned) row's, paired on "
                 "(seed, episode): the primary ratio counts a failed episode at the horizon (geometric mean, "
                 "bootstrap 95% interval); the censored one, over the episodes both finished, stands beside "
                 "it. The toughest row is the one with the highest primary ratio. *beats it*: the whole "
                 "primary interval is below 1 and the learned row failed no more of the paired episodes "
                 "than the toughest (see docs/metrics.md).", "",
                 "| setting | learned row | toughest other row | ratio, failures at the horizon [95% CI] "
                 "(n) | win / tie / loss | censored [95% CI] (n both finished) | success: it / toughest "
                 "| verdict |", "| --- " * 8 + "|"]
        for r in table.itertuples():
            censored = (f"{r.censored:.3f} [{r.censored_low:.3f}, {r.censored_high:.3f}] "
                        f"({r.n_both_finished})" if r.n_both_finished >= 2 else f"n/a ({r.n_both_finished})")
            lines.append(f"| {r.setting} | {r.row} | {r.toughest} | {r.ratio:.3f} [{r.low:.3f}, "
                         f"{r.high:.3f}] ({r.n_paired}) | {r.wins} / {r.ties} / {r.losses} | {censored} | "
                         f"{r.success:.0%} / {r.toughest_success:.0%} | {r.verdict} |")
        return [*lines, ""]

    def save(self, out: str | Path) -> Path:
        """Write the report folder atomically; returns it."""
        out = Path(out)
        with atomic_dir(out, self.manifest) as tmp:
            write_records(self, tmp)
            (tmp / "summary.md").write_text(self.summary())
        return out
