"""``pgmarl-sumo run``: every strategy on the same tasks, depots and closures in SUMO.

:func:`run_scenario` checks the configuration
(:func:`~pgmarl_sumo.sumo.config.prepare`), trains a PG-MARL policy on the
scenario's Topology when none is given, then runs every (strategy, episode) as a
job of :mod:`pgmarl_sumo.runs.executor` (libsumo: one simulation per process). A
failed episode is reported with its error and the others kept. The returned
:class:`SumoReport` holds the DataFrames and writes the output folder atomically;
wall-clock figures go to ``timing.csv``, so the result files are byte-identical for
the same seed. The steps are callable one by one (``sweep`` runs many configs' jobs
in one executor run): :func:`plan_jobs` trains and makes the jobs,
:meth:`JobPlan.report` turns their results into the report.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import tempfile
import time
from dataclasses import MISSING, dataclass, field, fields
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.allocation.bounds import MAX_TASKS
from pgmarl_sumo.core.closures import Closure, ClosureSchedule
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.jobkeys import former_value, job_key, key_data, plain
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.registry import STRATEGIES
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.validation import MAX_MANIFEST_BYTES, read_json
from pgmarl_sumo.runs.executor import finished, open_work, remove_work, run_jobs
from pgmarl_sumo.runs.manifest import PATH_FIELDS, input_files, input_path, portable, reproduction, sha256
from pgmarl_sumo.runs.outputs import atomic_dir, manifest_of
from pgmarl_sumo.sumo.adapter import SumoNetwork, edge_segments
from pgmarl_sumo.sumo.config import Prepared, RunConfig, episode_jobs, prepare
from pgmarl_sumo.sumo.job import Job, default_job_timeout
from pgmarl_sumo.sumo.rerouters import sumocfg_closures
from pgmarl_sumo.sumo.sim_outputs import PREFIX as SUMO_PREFIX
from pgmarl_sumo.sumo.sim_outputs import write_outputs
from pgmarl_sumo.sumo.worker import run_job

EPISODE_COLUMNS: tuple[str, ...] = (
    "strategy", "episode", "seed", "scenario", "n_vehicles", "n_tasks", "tasks_done", "tasks_unreachable",
    "success", "makespan_s", "makespan_bound_s", "wait_mean_s", "completion_mean_s", "completion_p95_s",
    "idle_s", "distance_m", "decisions", "collisions", "conflicts",
    "near_misses", "teleports", "fleet_teleports", "emergency_stops", "closures_applied", "reroutes",
    "command_errors", "fleet_lost", "missed_stops", "stalls", "background_teleports",
    "background_time_loss_s", "replans", "planner_timeouts", "error",
)
#: The files :meth:`SumoReport.load` reads (besides policies and SUMO's outputs).
RUN_FILES: tuple[str, ...] = ("manifest.json", "episodes.parquet", "timing.csv", "tasks.csv",
                              "trajectories.parquet", "closures.csv")
#: Wall-clock columns, kept apart in ``timing.csv`` so result files are byte-identical across reruns.
TIMING_COLUMNS: tuple[str, ...] = (
    "strategy", "episode", "compute_s", "loop_s", "sumo_s", "setup_s", "wall_s", "replan_median_s")


@dataclass
class SumoReport:
    """Everything one ``run`` measured."""

    config: RunConfig
    episodes: pd.DataFrame
    tasks: pd.DataFrame
    trajectories: pd.DataFrame
    closures: pd.DataFrame
    manifest: dict
    edges: pd.DataFrame
    depots: pd.DataFrame
    task_points: pd.DataFrame
    policies: dict[str, bytes] = field(default_factory=dict)
    """The policy file each learned strategy used, as written (``policy.npz`` for pgmarl,
    ``policy-STRATEGY.npz`` for the others)."""
    errors: list[str] = field(default_factory=list)
    sumo_outputs: dict[str, dict] = field(default_factory=dict)
    """SUMO's own outputs per job ``STRATEGY-EPISODE`` (:mod:`pgmarl_sumo.sumo.sim_outputs`)."""
    timing: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(TIMING_COLUMNS)))
    """Per (strategy, episode): controller and SUMO seconds (``timing.csv``)."""

    @classmethod
    def load(cls, folder: str | Path) -> SumoReport:
        """Read a saved ``run`` folder back: its records, manifest, policies and SUMO's outputs, the
        configuration and the network found where the folder is now (see
        :func:`config_from_manifest`); :class:`InputError` names what is missing."""
        from pgmarl_sumo.sumo.adapter import net_file_of
        from pgmarl_sumo.sumo.sim_outputs import read_outputs

        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"{folder}: no such output folder")
        missing = [f for f in RUN_FILES if not (folder / f).is_file()]
        if missing:
            raise InputError(f"{folder}: not a run output folder (missing {', '.join(missing)})")
        cfg = config_from_manifest(folder / "manifest.json")
        manifest = json.loads((folder / "manifest.json").read_text())
        edges = edge_segments(net_file_of(cfg.scenario))
        depots, task_points = map_points(edges, manifest["episodes"][0])
        policies = {("pgmarl" if p.stem == "policy" else p.stem.removeprefix("policy-")): p.read_bytes()
                    for p in sorted(folder.glob("policy*.npz"))}
        sumo = folder / "sumo"
        return cls(
            config=cfg, episodes=pd.read_parquet(folder / "episodes.parquet"),
            tasks=pd.read_csv(folder / "tasks.csv"),
            trajectories=pd.read_parquet(folder / "trajectories.parquet"),
            closures=pd.read_csv(folder / "closures.csv"), manifest=manifest, edges=edges, depots=depots,
            task_points=task_points, policies=policies, errors=list(manifest.get("errors", [])),
            sumo_outputs={d.name: read_outputs(d) for d in sorted(sumo.iterdir())} if sumo.is_dir() else {},
            timing=pd.read_csv(folder / "timing.csv"))

    def __repr__(self) -> str:
        n = self.episodes.groupby("strategy", sort=False).size()
        e = self.episodes
        failed = int((~e["success"].astype(bool) | (e["error"].fillna("") != "")).sum())
        most = int(n.max()) if len(n) else 0
        return (f"SumoReport({self.config.scenario.stem}: {len(n)} strategies × {most} episodes, {failed} "
                "failed; .episodes, .tasks, .trajectories, .closures, .timing, .manifest)")

    def _repr_html_(self) -> str:
        """The report's first screen, for notebooks: the verdict and its compact table."""
        from pgmarl_sumo.analysis.html import markdown_html

        return markdown_html(f"#### {self.config.scenario.stem}: verdict\n\n{self.verdict().markdown()}")

    def box_metrics(self) -> tuple[str, ...]:
        """The box plot's panels: the verdict's measure first (the completion time when tasks arrive)."""
        first = ("completion_mean_s",) if self.config.arrivals != "none" else ()
        return (*first, "makespan_s", "distance_m", "conflicts")

    def verdict(self):
        """Who is best against each reference strategy, who failed, the compact table
        (:func:`pgmarl_sumo.analysis.verdict.verdict`): by makespan, or by the mean completion time
        when the tasks arrive during the episode."""
        from pgmarl_sumo.analysis.verdict import verdict

        metric = "completion_mean_s" if self.config.arrivals != "none" else "makespan_s"
        return verdict(self.episodes, horizon_s=self.config.horizon_s, seed=self.config.seed, metric=metric)

    def simulated_s(self) -> tuple[float, float]:
        """The simulated time of every episode: (begin, end) in SUMO seconds."""
        begin = self.manifest.get("simulated_s", [0.0])[0]
        return float(begin), float(begin) + self.config.horizon_s

    def summary(self) -> str:
        """``summary.md``: the verdict, then every strategy's table, the paired tables, failures, timing."""
        from pgmarl_sumo.analysis.markdown import strategy_table

        cfg = self.config
        ok = self.episodes[self.episodes.error.fillna("") == ""]
        timed = self.episodes.merge(self.timing, on=["strategy", "episode"], how="left")
        lines = [
            f"# Inspection fleet in SUMO: {cfg.scenario.name}",
            "",
            f"{cfg.fleet} vehicles, {int(self.episodes.n_tasks.max())} tasks, "
            f"{cfg.episodes} episode(s) per strategy, horizon {cfg.horizon_s:g} s, seed {cfg.seed}; "
            f"{self.closure_note()}",
            "",
            "## Verdict",
            "",
            self.verdict().markdown(),
            "",
            "## Every strategy",
            "",
            "Collisions: SUMO collisions involving fleet vehicles (`--collision.action warn "
            "--collision.check-junctions`); near misses: SSM conflicts of fleet vehicles; conflicts: two "
            f"fleet vehicles entering the same edge within {cfg.decision_window_s:g} s. Makespan: a failed "
            "episode counts at the horizon.",
            "",
            strategy_table(timed, ["makespan_s", "completion_mean_s", "idle_s", "distance_m", "conflicts",
                                   "collisions", "near_misses", "teleports", "background_time_loss_s"],
                           label=str),
            "",
        ]
        for reference in ("hungarian-bfs-replan", "nexthop"):
            if len(ok) and reference in set(ok.strategy):
                lines += [self.paired(ok, reference), ""]
                if cfg.arrivals != "none":
                    lines += [self.paired(ok, reference, "completion_mean_s"), ""]
        if self.errors:
            lines += ["## Failed episodes", ""] + [f"- {e}" for e in self.errors] + [""]
        timing = self.manifest["timing"]
        lines.append(f"Wall time {timing['wall_s']:.1f} s: inside SUMO {timing['sumo_s']:.1f} s, inside the "
                     f"controllers {timing['controller_s']:.2f} s (summed over workers), training "
                     f"{timing['train_s']:.1f} s.")
        return "\n".join(lines) + "\n"

    def closure_note(self) -> str:
        """One sentence on the closures: runtime ones (and those never applied), the network's own."""
        kinds = self.all_closures()
        runtime = kinds[~kinds["network"]]
        begin, end = self.simulated_s()
        outside = runtime[~runtime["applied"]]
        never = (f", {len(outside)} of them outside the simulated time {begin:g}–{end:g} s and never applied "
                 f"({', '.join(f'{r.target} {r.begin_s:g}–{r.end_s:g} s' for r in outside.itertuples())})"
                 if len(outside) else "")
        own = kinds[kinds["network"]]
        permanent = int(own["permanent"].sum())
        timed = len(own) - permanent
        return (f"{len(runtime)} runtime closure(s){never}; the network's own: {permanent} closed the whole "
                f"run" + (f", {timed} timed" if timed else "") + ".")

    def paired(self, ok: pd.DataFrame, reference: str, metric: str = "makespan_s") -> str:
        """Every strategy against ``reference`` on the same episodes (:mod:`pgmarl_sumo.analysis.paired`),
        by makespan or by mean completion time."""
        from pgmarl_sumo.analysis.paired import bound_cells, bound_ratios, paired_comparison, paired_markdown

        table = paired_comparison(ok, metric, reference, seed=self.config.seed)
        bound = bound_cells(bound_ratios(ok, "makespan_s", "makespan_bound_s", seed=self.config.seed))
        lost = ok.groupby("strategy").fleet_lost.mean().rename("fleet lost / episode")
        controller = self.timing.groupby("strategy").compute_s.mean().rename("controller s / episode")
        per_episode = pd.concat([bound.rename("makespan ÷ bound [95% CI] (n)"), lost, controller],
                                axis=1).reindex(table.index)
        measure = "makespan" if metric == "makespan_s" else "mean completion"
        return "\n".join([
            f"### Paired against `{reference}` by {measure} (commitment rule: {self.config.commit}; closure "
            f"info: {self.config.closure_info}; weight: {self.config.weight})", "",
            f"Ratios of {measure} per episode, geometric means with bootstrap 95% intervals: the primary one "
            "over every episode both strategies ran, a failed episode at the horizon (win / tie / loss "
            "count it; a tie is within 1%), the censored one over the episodes both finished; success "
            "over all episodes with Wilson intervals. *beats it*: the primary interval is below 1 and the "
            "strategy failed no more of the paired episodes than the reference (see docs/metrics.md). "
            "makespan ÷ bound: over the free-flow bound no execution can beat (n/a past "
            f"{MAX_TASKS} tasks).", "",
            paired_markdown(table, reference, per_episode, measure),
        ])

    def all_closures(self) -> pd.DataFrame:
        """Runtime closures and the scenario's own rerouter closures (target, begin_s, end_s, source),
        with ``network`` (the scenario's own), ``permanent`` (the network's own, closed the whole
        simulated time) and ``applied`` (in force at some simulated time)."""
        return closure_kinds(self.closures, sumocfg_closures(self.config.scenario), self.simulated_s())

    def figures(self) -> dict:
        from pgmarl_sumo.analysis import figures

        closures = self.all_closures()
        stem = self.config.scenario.stem
        ok = self.episodes[self.episodes.error == ""]
        first = self.trajectories[self.trajectories.episode == 0] if len(self.trajectories) else None
        routes = {
            f"routes_{s}": figures.routes_map(self.edges, part, closures, self.depots, self.task_points,
                                              title=f"{stem}: routes of {s}, episode 0")
            for s, part in (first.groupby("strategy", sort=False) if first is not None else ())
        }
        return {
            **({"boxes": figures.episode_boxes(ok, self.box_metrics())} if len(ok) else {}),
            "map": figures.network_map(self.edges, closures, self.depots, self.task_points,
                                       title=f"{stem}: closures, depots, tasks"),
            "closures": figures.closure_timeline(closures, self.config.horizon_s,
                                                 title=f"{stem}: closures during the run",
                                                 begin_s=self.simulated_s()[0]),
            **routes,
        }

    def save(self, out: str | Path, *, overwrite: bool = True) -> Path:
        """Write the output folder atomically (the contract of :mod:`pgmarl_sumo.runs.outputs`;
        ``report.html`` last); returns it."""
        from pgmarl_sumo.analysis.html import write_report

        out = Path(out)
        with atomic_dir(out, portable(self.manifest, out), overwrite=overwrite) as tmp:
            write_records(self, tmp)
            for strategy, policy in self.policies.items():
                name = "policy.npz" if strategy == "pgmarl" else f"policy-{strategy}.npz"
                (tmp / name).write_bytes(policy)
            for job, entries in self.sumo_outputs.items():
                write_outputs(entries, tmp / "sumo" / job)
            for stem, fig in self.figures().items():
                fig.savefig(tmp / f"{stem}.png", dpi=120)
            (tmp / "summary.md").write_text(self.summary())
            write_report(tmp)
        return out


def closure_kinds(runtime: pd.DataFrame, own: ClosureSchedule,
                  simulated_s: tuple[float, float]) -> pd.DataFrame:
    """The runtime closures (a ``closures.csv`` frame) and the network's ``own``, with ``network``,
    ``permanent`` and ``applied`` (see :meth:`SumoReport.all_closures`)."""
    columns = ["target", "begin_s", "end_s", "source"]
    bundled = pd.DataFrame(own.records(), columns=columns).assign(network=True)
    frames = [f for f in (runtime.reindex(columns=columns).assign(network=False), bundled) if len(f)]
    out = (pd.concat(frames, ignore_index=True).drop_duplicates(ignore_index=True) if frames
           else bundled)
    begin, end = simulated_s
    out["network"] = out["network"].astype(bool)
    out["permanent"] = out["network"] & (out["begin_s"] <= begin) & (out["end_s"] >= end)
    out["applied"] = (out["begin_s"] < end) & (out["end_s"] > begin)
    return out


def write_records(report, folder: Path) -> None:
    """The record files of a run or sweep report: episodes (CSV and Parquet), timing, tasks,
    trajectories, closures."""
    report.episodes.to_csv(folder / "episodes.csv", index=False)
    report.episodes.to_parquet(folder / "episodes.parquet", index=False)
    report.timing.to_csv(folder / "timing.csv", index=False)
    report.tasks.to_csv(folder / "tasks.csv", index=False)
    report.trajectories.to_parquet(folder / "trajectories.parquet", index=False)
    report.closures.to_csv(folder / "closures.csv", index=False)


def versions() -> dict[str, str]:
    """Installed versions of the packages a run depends on."""
    out = {"python": platform.python_version()}
    for name in ("pgmarl-sumo", "eclipse-sumo", "libsumo", "sumolib", "numpy", "scipy", "pandas",
                 "networkx", "pyarrow"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def train_policy(cfg: RunConfig, network: SumoNetwork, out_file: Path, progress: bool) -> float:
    """Train PG-MARL on the scenario's Topology (closures at t = 0); returns seconds."""
    from pgmarl_sumo.core.policy_file import save_policy
    from pgmarl_sumo.grid.strategies import QPolicy
    from pgmarl_sumo.grid.training import train

    topo = network.topology
    pool = topo.largest_component()
    n_tasks = cfg.tasks if cfg.tasks_file is None else max(cfg.tasks, 1)
    if pool.size < cfg.fleet + n_tasks:
        raise InputError(f"{cfg.scenario}: {pool.size} connected junctions are too few to train on")

    def sampler(rng: np.random.Generator):
        pick = rng.choice(pool, size=cfg.fleet + n_tasks, replace=False)
        return topo, pick[: cfg.fleet], pick[cfg.fleet :]

    start = time.perf_counter()
    seq = np.random.SeedSequence([cfg.seed, 1])
    q, _ = train(sampler, cfg.fleet, cfg.q, cfg.rewards, np.random.default_rng(seq), progress=progress)
    save_policy(out_file, QPolicy(q, cfg.q), cfg.rewards, str(cfg.scenario))
    return time.perf_counter() - start


@dataclass
class JobPlan:
    """The executor jobs of one :class:`RunConfig` and what turning their results into a report needs."""

    prepared: Prepared
    jobs: list[Job]
    keys: list[str]
    policies: dict[str, Path]
    """The policy file of each learned strategy."""
    train_s: float

    def report(self, results: list[dict]) -> SumoReport:
        """The :class:`SumoReport` of these jobs' results (in the order of ``jobs``)."""
        p = self.prepared
        report = collect(p.cfg, p.network, self.jobs, results, p.runtime, p.static)
        report.policies = {s: f.read_bytes() for s, f in self.policies.items()}
        report.manifest["timing"]["train_s"] = self.train_s
        return report


def plan_jobs(prepared: Prepared, work: Path, files: Path | None = None, *, resume: bool = False,
              progress: bool = False, train: bool = True) -> JobPlan:
    """One job per (strategy, episode), scratch folders in ``work``; a trained policy goes to ``files``
    (default ``work``), trained here unless ``resume`` finds it. With ``train`` False nothing is
    trained: a learned strategy whose policy is not there yet keeps no policy, and no result of a
    finished job matches its keys (they hold the policy file's hash)."""
    from pgmarl_sumo.core.policy_file import load_policy

    cfg, network = prepared.cfg, prepared.network
    files = Path(work) if files is None else Path(files)
    files.mkdir(parents=True, exist_ok=True)

    policies: dict[str, Path] = {}
    train_s = 0.0
    for s in (s for s in cfg.strategies if STRATEGIES[s].learned):
        if cfg.policy is None:
            if not train and not _policy_file(cfg, s, files).exists():
                continue
            policies[s], secs = _trained_policy(cfg, s, network, files, resume, progress)
            train_s += secs
        else:
            policies[s] = Path(cfg.policy)
        load_policy(policies[s])  # refuse a bad file before any worker starts
    jobs, keys = episode_jobs(prepared, work, policies)
    return JobPlan(prepared, jobs, keys, policies, train_s)


def _policy_file(cfg: RunConfig, strategy: str, files: Path) -> Path:
    """Where the policy ``strategy`` drives with is kept in ``files``: named by what trains it."""
    trained_by = {k: getattr(cfg, k) for k in ("scenario", "fleet", "tasks", "seed", "q", "rewards")}
    if cfg.training == "sumo":  # rollouts of this very setting, with or without the yielding rule
        trained_by |= {k: getattr(cfg, k) for k in ("training", "horizon_s", "service_s", "closures",
                                                    "commit", "demand", "closure_info", "weight",
                                                    "decision_window_s")}
        trained_by["yielding"] = strategy == "pgmarl"
        trained_by |= {k: v for k, v in key_data(cfg).items()
                       if k in ("switch_margin", "ties", "sumo_shaping")}
    return files / f"{job_key('policy', trained_by)}.npz"


def _trained_policy(cfg: RunConfig, strategy: str, network: SumoNetwork, files: Path, resume: bool,
                    progress: bool) -> tuple[Path, float]:
    """The policy file ``strategy`` drives with, trained as ``cfg.training`` says unless ``resume`` finds
    it; returns it and the seconds spent training."""
    out = _policy_file(cfg, strategy, files)
    if resume and out.exists():
        return out, 0.0
    if cfg.training == "sumo":
        from pgmarl_sumo.runs.sumo_training import train_policy_in_sumo

        return out, train_policy_in_sumo(cfg, out, yielding=strategy == "pgmarl",
                                         progress=progress).attrs["train_s"]
    return out, train_policy(cfg, network, out, progress)


def fingerprint(cfg: RunConfig) -> dict[str, str]:
    """A digest of each setting of ``cfg`` that shapes its results (all but ``workers``; nested configs
    field by field) and of each input file's content: what a resumed run must share with the run it
    continues (:func:`~pgmarl_sumo.runs.executor.open_work`)."""
    def digest(value: object) -> str:
        return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()[:16]

    out = {}
    for name, value in config_record(cfg).items():
        if name == "workers":
            continue
        items = value.items() if isinstance(value, dict) else [(None, value)]
        out.update({name if sub is None else f"{name}.{sub}": digest(v) for sub, v in items})
    out.update({f"the content of {p}": sha256(p) for _, p in input_files(cfg) if Path(p).is_file()})
    return out


def run_scenario(cfg: RunConfig, *, progress: bool = True, work: str | Path | None = None,
                 resume: bool = False, retries: int = 0, job_timeout: float | None = None) -> SumoReport:
    """Run every strategy for every episode; see the module docstring.

    Jobs run through :func:`pgmarl_sumo.runs.executor.run_jobs`: each finished one
    is kept in ``work`` (a temporary folder, removed at the end, when None), so
    with ``resume`` an interrupted run recomputes only the missing jobs (and
    reuses a policy it trained) — when ``work`` was written by the same
    configuration (:func:`fingerprint`); a worker that dies, or an episode that
    makes no progress for ``job_timeout`` seconds (None:
    :func:`~pgmarl_sumo.sumo.job.default_job_timeout`), is retried ``retries``
    times, then reported as a failed episode. A ``work`` folder this call made
    is removed again if the input is refused.
    """
    wall = time.perf_counter()
    prepared = prepare(cfg)
    own = work is None
    path = Path(tempfile.mkdtemp(prefix="pgmarl-sumo-")) if own else Path(work)
    made = own or not path.exists()
    work = open_work(path, resume=resume, fingerprint=fingerprint(cfg))
    try:
        plan = plan_jobs(prepared, work, resume=resume, progress=progress)
        resumed = len(finished(work, plan.keys))
        workers = 1 if cfg.gui else (cfg.workers or os.cpu_count() or 1)
        results = run_jobs(run_job, plan.jobs, plan.keys, work, workers=workers, retries=retries,
                           progress=progress, desc="episodes",
                           job_timeout=job_timeout or default_job_timeout(cfg.horizon_s))
        report = plan.report(results)
    except InputError:
        if made:  # refused before any episode ran: nothing of it stays
            remove_work(work)
        raise
    finally:
        if own:
            remove_work(work)
    n = len(plan.jobs)
    report.manifest["jobs"] = {"total": n, "resumed": resumed, "run": n - resumed}
    report.manifest["timing"]["wall_s"] = time.perf_counter() - wall
    return report


def collect(cfg: RunConfig, network: SumoNetwork, jobs: list[Job], results: list[dict],
            runtime: ClosureSchedule, static: ClosureSchedule) -> SumoReport:
    """Turn the workers' results into the report's DataFrames."""
    rows, tasks, trajs, errors, times = [], [], [], [], []
    for job, r in zip(jobs, results, strict=True):
        keys = {"strategy": job.strategy, "episode": job.episode}
        row = {c: r.get(c, math.nan) for c in EPISODE_COLUMNS}
        row.update(keys, seed=job.seed, scenario=cfg.scenario.name, n_vehicles=cfg.fleet,
                   n_tasks=len(job.tasks), error=r["error"])
        rows.append(row)
        times.append({**keys, **{c: r.get(c, math.nan) for c in TIMING_COLUMNS[2:]}})
        if r["error"]:
            errors.append(f"{job.strategy} episode {job.episode}: {r['error']}")
            continue
        tasks.append(r["tasks"].assign(**keys))
        trajs.append(r["trajectories"].assign(**keys))
    sumo_outputs = {f"{j.strategy}-{j.episode}": {k: v for k, v in r.items() if k.startswith(SUMO_PREFIX)}
                    for j, r in zip(jobs, results, strict=True) if not r["error"]}
    episodes = pd.DataFrame(rows, columns=list(EPISODE_COLUMNS))
    timing = pd.DataFrame(times, columns=list(TIMING_COLUMNS))
    first = jobs[0]
    edges = edge_segments(network.net_file)
    closures = pd.DataFrame(runtime.records(), columns=["target", "begin_s", "end_s", "source"])
    static_closed = sorted({c.target for c in static.active(0.0)})
    ok = timing[episodes.error == ""]
    manifest = manifest_of(
        "run", config=config_record(cfg), **reproduction(cfg, jobs, runtime, static), versions=versions(),
        static_closed_edges=static_closed, simulated_s=[first.begin_s, first.begin_s + cfg.horizon_s],
        timing={"sumo_s": float(ok.sumo_s.sum()), "controller_s": float(ok.compute_s.sum())}, errors=errors)
    depots, task_points = map_points(edges, manifest["episodes"][0])
    return SumoReport(
        config=cfg, episodes=episodes,
        tasks=pd.concat(tasks, ignore_index=True) if tasks else pd.DataFrame(),
        trajectories=pd.concat(trajs, ignore_index=True) if trajs else pd.DataFrame(),
        closures=closures, manifest=manifest, edges=edges, depots=depots, task_points=task_points,
        errors=errors, timing=timing, sumo_outputs=sumo_outputs,
    )


def map_points(edges: pd.DataFrame, episode: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The depots and tasks of one of the manifest's ``episodes`` for the map (label, edge, x, y),
    placed along the edges' shapes."""
    from pgmarl_sumo.analysis.replay import point_on_edges

    def frame(rows: list[tuple[str, str, float]]) -> pd.DataFrame:
        out = pd.DataFrame(rows, columns=["label", "edge", "pos"])
        xy = point_on_edges(edges, out)
        return out.assign(x=xy[:, 0], y=xy[:, 1]).drop(columns="pos")

    return (frame([(f"depot {i}", e, p) for i, (e, p) in enumerate(episode["depots"])]),
            frame([(t["task_id"], t["edge"], t["pos"]) for t in episode["tasks"]]))


def config_record(cfg: RunConfig) -> dict:
    """``cfg`` as ``manifest.json`` records it (paths as strings); :func:`config_from_manifest` reads it
    back."""
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in plain(cfg).items()}


def config_from_manifest(path: str | Path):
    """The ``RunConfig`` a run's ``manifest.json`` recorded, its input files found where the folder is
    now (:func:`~pgmarl_sumo.runs.manifest.input_path`); one-line errors name the file."""
    path = Path(path)
    manifest = read_json(path, "manifest", MAX_MANIFEST_BYTES)
    try:
        data = manifest["config"]
        for name in PATH_FIELDS:
            if data.get(name) is not None:
                data[name] = input_path(path, manifest, name, data[name])
        known = {f.name for f in fields(RunConfig)}
        unknown = set(data) - known
        if unknown:
            raise InputError(f"{path}: config: unknown field {sorted(unknown)[0]!r}")
        for f in fields(RunConfig):  # a manifest from before a keyed_unless field: the value it ran under
            if f.name not in data and (old := former_value(f)) is not MISSING:
                data[f.name] = old
        data["q"] = QConfig(**data["q"])
        data["rewards"] = RewardConfig(**data["rewards"])
        data["closures"] = tuple(Closure(**c) for c in data["closures"])
        data["depots"] = tuple(tuple(d) for d in data["depots"])
        for key in ("strategies", "sumo_args"):
            data[key] = tuple(data[key])
        return RunConfig(**data)
    except InputError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"{path}: not a run manifest ({type(exc).__name__}: {exc})") from None
