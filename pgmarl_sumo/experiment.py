"""The paper's grid experiment: train PG-MARL, evaluate three strategies, report.

:func:`run_paper` trains the Q-tables on scenarios sampled on the map,
evaluates every strategy on the same test scenarios (the same tie-breaking
random stream per iteration for each strategy) and returns a
:class:`PaperReport` whose :meth:`~PaperReport.save` writes the output folder
of DESIGN.md.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.episode import EpisodeRecord, run_episode
from pgmarl_sumo.grid import PAPER_MAP, GridMap, Scenario, sample_scenario, scenarios_json
from pgmarl_sumo.outputs import atomic_dir
from pgmarl_sumo.policies import STRATEGY_NAMES, QPolicy, make_strategy
from pgmarl_sumo.policy_file import save_policy
from pgmarl_sumo.qlearning import PoolSampler, QConfig, train
from pgmarl_sumo.rewards import RewardConfig
from pgmarl_sumo.topology import ACTIONS


@dataclass(frozen=True)
class PaperConfig:
    """The grid experiment; defaults are the paper's (Sections 2–3)."""

    map: tuple[str, ...] = PAPER_MAP
    """Training map (rows top to bottom, ``#`` barrier)."""
    n_agents: int = 3
    """Fleet size N."""
    n_tasks: int = 6
    """Tasks per scenario M."""
    tests: int = 50
    """Test scenarios (ignored when scenarios are given)."""
    max_steps: int = 200
    """Step cap of every episode."""
    seed: int = 0
    """Master seed: training, scenario sampling and tie-breaking derive from it."""
    strategies: tuple[str, ...] = STRATEGY_NAMES
    """Strategies to evaluate."""
    q: QConfig = field(default_factory=QConfig)
    """Q-learning settings."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights and shaping form."""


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

    def summary(self) -> str:
        """``summary.md``: per-strategy table and the check of the paper's claims."""
        from analysis.claims import paper_claims
        from analysis.markdown import strategy_table

        cfg = self.config
        lines = [
            "# PG-MARL grid experiment",
            "",
            f"{len(self.scenarios)} test scenarios, {cfg.n_agents} agents, {cfg.n_tasks} tasks, "
            f"step cap {cfg.max_steps}, {cfg.q.episodes} training episodes, seed {cfg.seed}; "
            f"state `{cfg.q.state_kind}`, sensing `{cfg.q.sensing}`, shaping `{cfg.rewards.shaping}`.",
            "Collisions are blocked moves (static: barrier/boundary; agent: vertex or swap "
            "conflict, `block_both`). Idle agents wait. CIs are 95% Student-t intervals of the mean.",
            "",
            strategy_table(self.eval, ["total_steps", "collisions", "makespan"]),
            "",
            "## The paper's claims against this run",
            "",
            paper_claims(self.eval, self.train_log, self.timing),
            "",
        ]
        return "\n".join(lines)

    def figures(self) -> dict:
        """The paper's Figures 2–6 as matplotlib figures, keyed by file stem."""
        from analysis import figures

        return {
            "fig2_training_steps": figures.training_steps(self.train_log),
            "fig3_training_collisions": figures.training_collisions(self.train_log),
            "fig4_total_steps": figures.steps_box(self.eval),
            "fig5_compute_time": figures.compute_time(self.timing),
            "fig6_collisions": figures.collisions_box(self.eval),
        }

    def save(self, out: str | Path) -> Path:
        """Write the output folder atomically; returns its path."""
        out = Path(out)
        with atomic_dir(out) as tmp:
            self.train_log.to_csv(tmp / "train_log.csv", index=False)
            self.eval.to_csv(tmp / "eval.csv", index=False)
            self.timing.to_csv(tmp / "timing.csv", index=False)
            self.trajectories.to_csv(tmp / "trajectories.csv", index=False)
            (tmp / "scenarios.json").write_text(scenarios_json(self.scenarios))
            (tmp / "config.json").write_text(json.dumps(asdict(self.config), indent=1))
            save_policy(tmp / "policy.npz", self.policy, self.config.rewards, "grid")
            for stem, fig in self.figures().items():
                fig.savefig(tmp / f"{stem}.png", dpi=120, bbox_inches="tight")
            (tmp / "summary.md").write_text(self.summary())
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


def run_paper(
    cfg: PaperConfig = PaperConfig(),
    scenarios: list[Scenario] | None = None,
    *,
    progress: bool = True,
) -> PaperReport:
    """Train PG-MARL on ``cfg.map`` and evaluate every strategy on the test scenarios.

    With ``scenarios`` given, those are the tests (each on its own map);
    otherwise ``cfg.tests`` are sampled on ``cfg.map``.
    """
    seq_train, seq_tests, seq_eval = np.random.SeedSequence(cfg.seed).spawn(3)
    grid = GridMap(cfg.map)

    # the draws of sample_scenario on the map, as nodes
    sampler = PoolSampler.largest_component(grid.topology, cfg.n_agents, cfg.n_tasks)
    start = time.perf_counter()
    q, train_log = train(sampler, cfg.n_agents, cfg.q, cfg.rewards,
                         np.random.default_rng(seq_train), progress=progress)
    train_s = time.perf_counter() - start
    policy = QPolicy(q, cfg.q)

    if scenarios is None:
        rng = np.random.default_rng(seq_tests)
        scenarios = [sample_scenario(grid, cfg.n_agents, cfg.n_tasks, rng) for _ in range(cfg.tests)]
    grids = {s.map: GridMap(s.map) for s in scenarios}
    eval_seeds = seq_eval.spawn(len(scenarios))

    rows, trajs = [], []
    for name in cfg.strategies:
        strategy = make_strategy(name, policy)
        for i, s in enumerate(scenarios):
            g = grids[s.map]
            tasks = g.nodes(s.tasks)
            rec = run_episode(strategy, g.topology, g.nodes(s.agents), tasks,
                              np.random.default_rng(eval_seeds[i]), cfg.max_steps)
            rows.append({"strategy": name, "iteration": i, **rec.metrics()})
            trajs.append(trajectory_columns(name, i, rec, g, tasks))
    evaluation = pd.DataFrame(rows)
    per = evaluation.groupby("strategy", sort=False)[["exec_s", "decisions"]].sum()
    timing = pd.DataFrame(
        [{"strategy": "pgmarl", "phase": "train", "seconds": train_s, "decisions": None}]
        + [{"strategy": k, "phase": "exec", "seconds": v.exec_s, "decisions": int(v.decisions)}
           for k, v in per.iterrows()]
    )
    trajectories = pd.DataFrame({k: np.concatenate([t[k] for t in trajs]) for k in trajs[0]})
    return PaperReport(cfg, policy, train_log, evaluation, timing, trajectories, list(scenarios))
