"""The paper's grid experiment: train PG-MARL, evaluate three strategies, report.

:func:`run_paper` trains the Q-tables on scenarios sampled on the map, evaluates
every strategy on the same test scenarios (the same tie-breaking random stream per
iteration for each strategy) and returns a :class:`PaperReport` whose
:meth:`~PaperReport.save` writes the output folder (``docs/outputs.md``): the
records, the paper's Figures 2–6, the check of its claims and ``report.html``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.core.observation import sign_actions
from pgmarl_sumo.core.policy_file import save_policy
from pgmarl_sumo.core.registry import NO_LEARNING_SUFFIX
from pgmarl_sumo.core.topology import ACTIONS
from pgmarl_sumo.grid.episode import EpisodeRecord, run_episode
from pgmarl_sumo.grid.maps import GridMap, Scenario, sample_scenario, scenarios_json
from pgmarl_sumo.grid.shield import Shielded
from pgmarl_sumo.grid.strategies import (
    SHIELD_SUFFIX,
    QPolicy,
    Strategy,
    make_strategy,
)
from pgmarl_sumo.grid.training import PoolSampler, train
from pgmarl_sumo.runs.grid_configs import PaperConfig
from pgmarl_sumo.runs.outputs import atomic_dir, manifest_of


@dataclass
class PaperReport:
    """Everything one ``paper`` run measured, as DataFrames."""

    config: PaperConfig
    policy: QPolicy
    train_log: pd.DataFrame
    eval: pd.DataFrame
    timing: pd.DataFrame
    trajectories: pd.DataFrame
    scenarios: list[Scenario]
    reference: pd.DataFrame | None = None
    """``eval.csv``-style records of :attr:`PaperConfig.reference` (with its planning counters) and of
    pgmarl's no-learning control (``pgmarl:no-learning``)."""

    def gap(self) -> pd.DataFrame:
        """Per strategy (and the reference): mean steps and makespan and their paired ratios to
        the reference (the optimality gap) and to ``hungarian-bfs``, same test scenarios."""
        from pgmarl_sumo.analysis.stats import ratio_to

        df = pd.concat([self.eval, self.reference], ignore_index=True)
        names = list(df["strategy"].drop_duplicates())
        out = pd.DataFrame({"strategy": names})
        means = df.groupby("strategy", sort=False)[["success", "total_steps", "makespan"]].mean()
        for col in means.columns:
            out[col] = out["strategy"].map(means[col])
        for base in (self.config.reference, "hungarian-bfs"):
            if base in names:
                for metric in ("total_steps", "makespan"):
                    r = ratio_to(df, "strategy", metric, base, pair_on="iteration", ci=False)
                    r = r.set_index("strategy")
                    out[f"{metric.removeprefix('total_')} ÷ {base}"] = out["strategy"].map(r["ratio"])
        if "plan_s" in df.columns:
            out["plan ms / episode"] = out["strategy"].map(1000 * df.groupby("strategy")["plan_s"].mean())
        return out

    def summary(self) -> str:
        """``summary.md``: per-strategy table and the check of the paper's claims."""
        from pgmarl_sumo.analysis.claims import paper_claims
        from pgmarl_sumo.analysis.markdown import strategy_table
        from pgmarl_sumo.analysis.markdown import table as md_table

        cfg = self.config
        lines = [
            "# PG-MARL grid experiment",
            "",
            f"{len(self.scenarios)} test scenarios, {cfg.n_agents} agents, {cfg.n_tasks} tasks, "
            f"step cap {cfg.max_steps}, {cfg.q.episodes} training episodes, seed {cfg.seed}; "
            f"state `{cfg.q.state_kind}`, sensing `{cfg.q.sensing}`, shaping `{cfg.rewards.shaping}`"
            + (f"; pgmarl is the ablation variant `{cfg.variant}`." if cfg.variant else "."),
            "Collisions are blocked moves (static: barrier/boundary; agent: vertex or swap "
            "conflict, `block_both`). Idle agents wait. CIs are 95% percentile bootstrap intervals of "
            "the mean and Wilson intervals of the success rate.",
            "",
            strategy_table(self.eval, ["total_steps", "collisions", "makespan"]),
            "",
        ]
        if self.reference is not None:
            lines += [
                "## Optimality gap and the no-learning control",
                "",
                f"Each strategy's mean total steps and makespan over those of `{cfg.reference}` "
                "(the same Hungarian assignments, each leg planned jointly by conflict-based search: "
                "minimum sum of costs, no collision) and of `hungarian-bfs` on the same test scenarios; "
                f"`{SEQUENCE_PLANNER}` plans the same legs to the targets of a minimum-makespan sequence "
                "plan of every task. "
                f"`pgmarl{NO_LEARNING_SUFFIX}` is pgmarl's no-learning control: the same executor with "
                "the Q-table replaced by \"move where the state's direction signs point\".",
                "",
                md_table(self.gap(), floatfmt=".3f"),
                "",
            ]
        lines += [
            "## The paper's claims against this run",
            "",
            paper_claims(self.eval, self.train_log, self.timing),
            "",
        ]
        return "\n".join(lines)

    def figures(self) -> dict:
        """The paper's Figures 2–6 as matplotlib figures, keyed by file stem."""
        from pgmarl_sumo.analysis import figures

        return {
            "fig2_training_steps": figures.training_steps(self.train_log),
            "fig3_training_collisions": figures.training_collisions(self.train_log),
            "fig4_total_steps": figures.steps_box(self.eval),
            "fig5_compute_time": figures.compute_time(self.timing),
            "fig6_collisions": figures.collisions_box(self.eval),
        }

    def save(self, out: str | Path, *, overwrite: bool = True) -> Path:
        """Write the output folder atomically (the contract of :mod:`pgmarl_sumo.runs.outputs`;
        ``report.html`` last); returns it."""
        from pgmarl_sumo.analysis.html import write_report

        out = Path(out)
        with atomic_dir(out, manifest_of("paper", config=asdict(self.config)), overwrite=overwrite) as tmp:
            self.train_log.to_csv(tmp / "train_log.csv", index=False)
            self.eval.to_csv(tmp / "eval.csv", index=False)
            self.timing.to_csv(tmp / "timing.csv", index=False)
            self.trajectories.to_csv(tmp / "trajectories.csv", index=False)
            if self.reference is not None:
                self.reference.to_csv(tmp / "reference.csv", index=False)
            (tmp / "scenarios.json").write_text(scenarios_json(self.scenarios))
            (tmp / "config.json").write_text(json.dumps(asdict(self.config), indent=1))
            save_policy(tmp / "policy.npz", self.policy, self.config.rewards, "grid")
            for stem, fig in self.figures().items():
                fig.savefig(tmp / f"{stem}.png", dpi=120)
            (tmp / "summary.md").write_text(self.summary())
            write_report(tmp)
        return out


def trajectory_columns(
    strategy: str, iteration: int, rec: EpisodeRecord, grid: GridMap, task_nodes: np.ndarray
) -> dict[str, np.ndarray]:
    """``trajectories.csv`` columns of one episode: one row per agent for every t = 0…T."""
    steps, n = rec.positions.shape
    cells = grid.cell_of_node[rec.positions.ravel()]
    task_of_node = np.full(grid.topology.n_nodes, -1)
    task_of_node[task_nodes] = np.arange(task_nodes.size)
    tgt = rec.targets.ravel()
    names = np.array(ACTIONS + ("",), dtype=object)
    acts = np.vstack([rec.actions, np.full((1, n), len(ACTIONS))]).ravel()
    return {
        "strategy": np.full(steps * n, strategy, dtype=object),
        "iteration": np.full(steps * n, iteration),
        "t": np.repeat(np.arange(steps), n),
        "agent": np.tile(np.arange(n), steps),
        "row": cells[:, 0],
        "col": cells[:, 1],
        "action": names[acts],
        "target": np.where(tgt >= 0, task_of_node[np.maximum(tgt, 0)], -1),
    }


@dataclass(frozen=True)
class EvalJob:
    """Some strategies of a paper run evaluated on its test scenarios: plain data, so a worker process
    can run it (see :func:`evaluate_strategies`)."""

    cfg: PaperConfig
    q: np.ndarray
    scenarios: tuple[Scenario, ...]
    names: tuple[str, ...]


#: pgmarl's no-learning control in ``reference.csv``: its executor, the table replaced by "move where
#: the signs point".
CONTROL = f"pgmarl{NO_LEARNING_SUFFIX}"
#: run beside the reference: the reference's legs to the targets of a sequence plan of every task
SEQUENCE_PLANNER = "vrp-cbs"


def evaluate_strategies(job: EvalJob) -> dict:
    """Each of the job's strategies, built afresh, run on every scenario with that scenario's
    tie-breaking stream: ``eval`` rows and ``trajectories`` of ``cfg.strategies``, ``reference``
    rows of the others."""
    cfg, scenarios = job.cfg, job.scenarios
    eval_seeds = np.random.SeedSequence(cfg.seed).spawn(3)[2].spawn(len(scenarios))
    grids = {s.map: GridMap(s.map) for s in scenarios}
    policy = QPolicy(job.q, cfg.q)
    rows: dict[str, list] = {"eval": [], "reference": []}
    trajs = []
    for name in job.names:
        ours = name in cfg.strategies
        table = np.eye(5)[sign_actions()][None] if name == CONTROL else job.q
        if cfg.variant is not None and name.removesuffix(SHIELD_SUFFIX) in ("pgmarl", CONTROL):
            from pgmarl_sumo.runs.ablation import VARIANTS, make_variant_strategy

            strategy: Strategy = make_variant_strategy(VARIANTS[cfg.variant], table, cfg.q)
            if name.endswith(SHIELD_SUFFIX) and not isinstance(strategy, Shielded):
                strategy = Shielded(strategy)
        elif name == CONTROL:
            strategy = QPolicy(table, cfg.q)
        else:
            strategy = make_strategy(name, policy)
        for i, s in enumerate(scenarios):
            g = grids[s.map]
            tasks = g.nodes(s.tasks)
            rec = run_episode(strategy, g.topology, g.nodes(s.agents), tasks,
                              np.random.default_rng(eval_seeds[i]), cfg.max_steps)
            stats = strategy.stats() if hasattr(strategy, "stats") else {}
            rows["eval" if ours else "reference"].append({"strategy": name, "iteration": i, **rec.metrics(),
                                                          **stats})
            if ours:
                trajs.append(trajectory_columns(name, i, rec, g, tasks))
    out = {k: pd.DataFrame(v) for k, v in rows.items() if v}
    if trajs:
        out["trajectories"] = pd.DataFrame({k: np.concatenate([t[k] for t in trajs]) for k in trajs[0]})
    return out


def run_paper(
    cfg: PaperConfig = PaperConfig(),  # noqa: B008 (frozen: one shared default is safe)
    scenarios: list[Scenario] | None = None,
    *,
    progress: bool = True,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
) -> PaperReport:
    """Train PG-MARL on ``cfg.map`` and evaluate every strategy on the test scenarios.

    With ``scenarios`` given, those are the tests (each on its own map);
    otherwise ``cfg.tests`` are sampled on ``cfg.map``. With ``workers`` > 1
    (or ``backend`` "ray") each strategy is evaluated in a job of its own,
    ``workers`` at a time (:func:`pgmarl_sumo.runs.backends.run_all`); the results
    are the same either way.
    """
    from pgmarl_sumo.runs.backends import run_all

    seq_train, seq_tests, _ = np.random.SeedSequence(cfg.seed).spawn(3)
    grid = GridMap(cfg.map)

    # the draws of sample_scenario on the map, as nodes
    sampler = PoolSampler.largest_component(grid.topology, cfg.n_agents, cfg.n_tasks)
    start = time.perf_counter()
    q, train_log = train(sampler, cfg.n_agents, cfg.q, cfg.rewards,
                         np.random.default_rng(seq_train), progress=progress)
    train_s = time.perf_counter() - start
    if scenarios is None:
        rng = np.random.default_rng(seq_tests)
        scenarios = [sample_scenario(grid, cfg.n_agents, cfg.n_tasks, rng) for _ in range(cfg.tests)]

    names = [*cfg.strategies, *([cfg.reference, SEQUENCE_PLANNER] if cfg.reference else []), CONTROL]
    # in this process: one job of every strategy; else one job per strategy, queued to the workers
    groups = [tuple(names)] if workers <= 1 and backend == "local" else [(n,) for n in names]
    jobs = [EvalJob(cfg, q, tuple(scenarios), g) for g in groups]
    results = run_all(evaluate_strategies, jobs, [f"eval-{i}" for i in range(len(jobs))], workers=workers,
                      backend=backend, address=address, progress=progress, desc="evaluation")
    evaluation, reference, trajectories = (
        pd.concat([r[k] for r in results if k in r], ignore_index=True)
        for k in ("eval", "reference", "trajectories"))
    per = evaluation.groupby("strategy", sort=False)[["exec_s", "decisions"]].sum()
    timing = pd.DataFrame(
        [{"strategy": "pgmarl", "phase": "train", "seconds": train_s, "decisions": None}]
        + [{"strategy": k, "phase": "exec", "seconds": v.exec_s, "decisions": int(v.decisions)}
           for k, v in per.iterrows()]
    )
    return PaperReport(cfg, QPolicy(q, cfg.q), train_log, evaluation, timing, trajectories, list(scenarios),
                       reference)
