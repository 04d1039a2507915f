"""Ablation and generalisation studies of PG-MARL: what makes the learned policy earn its place.

One factor at a time from the paper's setup, plus combinations of the best
(:class:`Variant` fields: state signal, sensing, shaping, shared table, learning-rate
decay, reassignment, tie, loop and stay rules, a back-off, the shield). Variants that
differ only in execution share the tables of their training key
(:meth:`Variant.training_key`). Per training seed, every variant and reference
strategy (:data:`REFERENCES`) runs on the same held-out scenarios with the same tie
stream; statistics across seeds take per-seed means first. The generalisation
study trains on random 10×10 maps and tests on the paper map and random 10×10,
20×20 and 40×40 ones (:func:`scaled_setting`). ``docs/grid.md`` gives the protocol.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from pgmarl_sumo.core.loops import LoopMemory
from pgmarl_sumo.core.observation import Sensing, StateKind, sign_actions
from pgmarl_sumo.core.qtable import QConfig, greedy_actions
from pgmarl_sumo.core.registry import NO_LEARNING_SUFFIX
from pgmarl_sumo.core.rewards import RewardConfig, Shaping
from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.core.validation import COUNT, SEED, Range, check_fields, check_names
from pgmarl_sumo.grid.episode import run_episode
from pgmarl_sumo.grid.fleet import FleetEnv, Reassign
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, Scenario, random_map, sample_scenario
from pgmarl_sumo.grid.shield import Shielded
from pgmarl_sumo.grid.strategies import ALL_STRATEGIES, QPolicy, make_strategy
from pgmarl_sumo.grid.strategy import Strategy
from pgmarl_sumo.grid.training import PoolSampler, observe, train
from pgmarl_sumo.runs.outputs import atomic_dir, manifest_of

TieBreak = Literal["random", "first"]
#: centralised or baseline strategies run on the same scenarios as every variant
REFERENCES: tuple[str, ...] = ("hungarian-bfs", "hungarian-bfs+shield", "hungarian-pp", "hungarian-cbs",
                               "vrp-cbs", "greedy")
#: the pseudo-row of each scenario's lower bounds (:meth:`pgmarl_sumo.grid.maps.Scenario.bounds`)
BOUND = "lower-bound"
#: (metric, reference) ratios of the summary table; hungarian-cbs and the lower bound give the
#: optimality gap (``decisions``, one per agent-step with a target, is the sum of costs)
GAPS: tuple[tuple[str, str], ...] = (
    ("total_steps", "hungarian-bfs"), ("total_steps", "hungarian-pp"), ("total_steps", "hungarian-cbs"),
    ("total_steps", BOUND), ("decisions", "hungarian-cbs"), ("decisions", BOUND),
    ("makespan", "hungarian-bfs"), ("makespan", "hungarian-cbs"), ("makespan", BOUND),
)


@dataclass(frozen=True)
class Variant:
    """One PG-MARL configuration; defaults are the paper's."""

    state_kind: StateKind = "target-sign"
    """Direction signal: sign to the target (paper) or sign of the BFS next hop."""
    sensing: Sensing = "static"
    """O_local: static obstacles only (paper) or teammates in adjacent nodes too."""
    shaping: Shaping = "paper"
    """Shaping form used in training: paper, ng or none."""
    shared_table: bool = False
    """Train one Q-table shared by all agents (parameter sharing) instead of one per agent."""
    alpha_end: float | None = None
    """Final learning rate of a linear α decay from 0.1 (``None``: constant α, paper)."""
    reassign: Reassign = "on-completion"
    """When targets are recomputed at execution (training always on completion)."""
    tie_break: TieBreak = "random"
    """Ties of the greedy Q action: uniformly random (paper) or the first action."""
    loop_breaker: int = 0
    """Window W: skip actions leading to a node visited in the last W steps (0: off)."""
    no_stay: bool = False
    """An agent with a target never picks Stay: the greedy choice is over the four moves
    (waiting is then the shield's decision, or a blocked move without it)."""
    back_off: bool = False
    """Never move into a teammate the proximity sensor reports; an agent whose last move was
    blocked waits or takes another free move (uniformly at random), and one whose distance to
    its target has not improved for two steps takes a random free move with probability 1/2
    (breaks stand-offs and dances without messages)."""
    wary: bool = False
    """With the back-off: also avoid a free cell another agent is next to (a range-2
    proximity reading, wider than the paper's O_local), taking the best safe move or
    waiting instead; the no-progress rule may still enter it."""
    shield: bool = False
    """Execute behind the PIBT safety shield."""

    def training_key(self) -> tuple:
        """The settings that need their own training run."""
        return (self.state_kind, self.sensing, self.shaping, self.shared_table, self.alpha_end)


_NH = Variant(state_kind="next-hop-sign")
_NH_TM = replace(_NH, sensing="static+teammates")
_NH_SH = replace(_NH, shared_table=True)
_BEST = replace(_NH, alpha_end=0.01)
#: registry of named variants: one factor at a time from ``paper``, then combinations
VARIANTS: dict[str, Variant] = {
    "paper": Variant(),
    "state=next-hop": _NH,
    "sensing=teammates": Variant(sensing="static+teammates"),
    "shaping=ng": Variant(shaping="ng"),
    "shaping=none": Variant(shaping="none"),
    "shared-table": Variant(shared_table=True),
    "alpha-decay": Variant(alpha_end=0.01),
    "reassign=every-step": Variant(reassign="every-step"),
    "tie=first": Variant(tie_break="first"),
    "loop-breaker": Variant(loop_breaker=4),
    "no-stay": Variant(no_stay=True),
    "shield": Variant(shield=True),
    "next-hop+teammates": _NH_TM,
    "next-hop+shield": replace(_NH, shield=True),
    "next-hop+loop+shield": replace(_NH, loop_breaker=4, shield=True),
    "next-hop+shared": _NH_SH,
    "next-hop+shared+shield": replace(_NH_SH, shield=True),
    "next-hop+decay": _BEST,
    "next-hop+decay+loop": replace(_BEST, loop_breaker=4),
    "next-hop+decay+shield": replace(_BEST, shield=True),
    "next-hop+decay+loop+shield": replace(_BEST, loop_breaker=4, shield=True),
    "next-hop+teammates+decay": replace(_BEST, sensing="static+teammates"),
    "next-hop+teammates+decay+loop": replace(_BEST, sensing="static+teammates", loop_breaker=4),
    "next-hop+teammates+decay+shield": replace(_BEST, sensing="static+teammates", shield=True),
    "next-hop+teammates+decay+back-off": replace(_BEST, sensing="static+teammates", back_off=True),
    "next-hop+teammates+decay+wary-back-off": replace(_BEST, sensing="static+teammates", back_off=True,
                                                      wary=True),
    "next-hop+teammates+decay+wary-back-off+shield": replace(_BEST, sensing="static+teammates",
                                                             back_off=True, wary=True, shield=True),
    "next-hop+shared+decay+shield": replace(_BEST, shared_table=True, shield=True),
}
#: the default ablation (one training run per seed and distinct training key: 10 here)
ABLATION_VARIANTS: tuple[str, ...] = (
    "paper", "state=next-hop", "sensing=teammates", "shaping=ng", "shaping=none",
    "shared-table", "alpha-decay", "reassign=every-step", "tie=first", "loop-breaker",
    "no-stay", "shield", "next-hop+teammates", "next-hop+shield", "next-hop+decay",
    "next-hop+decay+shield", "next-hop+teammates+decay", "next-hop+teammates+decay+shield",
    "next-hop+teammates+decay+back-off", "next-hop+teammates+decay+wary-back-off",
    "next-hop+teammates+decay+wary-back-off+shield",
)
#: the default generalisation study: the paper's setup and the best variant, ± shield
GENERALISATION_VARIANTS: tuple[str, ...] = (
    "paper", "next-hop+teammates+decay", "next-hop+teammates+decay+shield",
    "next-hop+teammates+decay+back-off", "next-hop+teammates+decay+wary-back-off",
    "next-hop+teammates+decay+wary-back-off+shield",
)


def variant(name: str) -> Variant:
    """The variant called ``name``; ``KeyError`` lists the valid names."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise KeyError(f"unknown variant {name!r}; valid: {', '.join(VARIANTS)}") from None


@dataclass
class LearnedPolicy(QPolicy):
    """Q-table execution with the variant's tie-breaking, loop-breaker and reassignment."""

    tie_break: TieBreak = "random"
    loop_breaker: int = 0
    reassign: str = "on-completion"
    no_stay: bool = False
    back_off: bool = False
    wary: bool = False
    name = "pgmarl"

    def __post_init__(self) -> None:
        self._env: FleetEnv | None = None

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        qrows = self.rows(np.arange(env.pos.size), observe(env, self.cfg))
        if self.no_stay:
            qrows = qrows.copy()
            qrows[:, STAY] = -np.inf
        if self.tie_break == "random":
            acts = greedy_actions(qrows, rng)
        else:
            acts = np.argmax(qrows, axis=1)
        if self.loop_breaker:
            acts = self._break_loops(env, qrows, acts)
        if self.back_off:
            acts = self._back_off(env, qrows, acts, rng)
        return np.where(env.targets >= 0, acts, STAY)

    def kernel_args(self) -> dict | None:
        """QPolicy's, with first-index ties, no stay and every-step reassignment; the loop breaker
        and the back-off run in Python."""
        if self.loop_breaker or self.back_off:
            return None
        return {**super().kernel_args(), "first_ties": self.tie_break == "first", "no_stay": self.no_stay,
                "every_step": self.reassign == "every-step"}

    def _back_off(self, env: FleetEnv, qrows: np.ndarray, acts: np.ndarray,
                  rng: np.random.Generator) -> np.ndarray:
        """Mask moves into sensed teammates; after a blocked move or two steps without progress,
        a random free move half the time."""
        k = env.pos.size
        dist = env.target_fields()[np.arange(k), env.pos]
        if env is not getattr(self, "_bo_env", None):
            self._bo_env, self._best, self._still = env, np.full(k, np.inf), np.zeros(k, dtype=int)
            self._target = env.targets.copy()
            self._last_pos, self._last_act = env.pos.copy(), np.full(k, STAY)
        blocked = (self._last_act != STAY) & (env.pos == self._last_pos)
        renewed = env.targets != self._target
        self._target = env.targets.copy()
        self._best[renewed] = np.inf
        better = dist < self._best
        self._still = np.where(better, 0, self._still + 1)
        self._best = np.minimum(self._best, dist)
        dest = env.topology.move_table()[env.pos]
        occupied = np.zeros(env.topology.n_nodes, dtype=bool)
        occupied[env.pos] = True
        free = (dest >= 0) & ~occupied[np.maximum(dest, 0)]
        free[:, STAY] = False
        safe = free
        if self.wary:
            reach = dest[:, :STAY][dest[:, :STAY] >= 0]
            contested = np.bincount(reach, minlength=env.topology.n_nodes) >= 2
            safe = free & ~contested[np.maximum(dest, 0)]
        best = np.argmax(np.where(safe, qrows, -np.inf), axis=1)
        out = np.where(safe[np.arange(acts.size), acts] | (acts == STAY), acts,
                       np.where(safe.any(axis=1), best, STAY))
        stuck = (self._still >= 2) & free.any(axis=1) & (rng.random(acts.size) < 0.5)
        out = np.where(stuck, np.argmax(free * rng.random(free.shape), axis=1), out)
        other = free.copy()
        other[np.arange(k), self._last_act] = False
        other[:, STAY] = True
        out = np.where(blocked, np.argmax(other * rng.random(other.shape), axis=1), out)
        self._last_pos, self._last_act = env.pos.copy(), out
        return out

    def _break_loops(self, env: FleetEnv, qrows: np.ndarray, acts: np.ndarray) -> np.ndarray:
        """Best-Q action whose node (blocked moves: the own node) was not visited recently."""
        if env is not self._env:
            self._env = env
            self._memory = LoopMemory(window=self.loop_breaker)
        dest = env.topology.move_table()[env.pos]
        dest = np.where(dest >= 0, dest, env.pos[:, None])
        fresh = np.array([[not self._memory.seen(i, int(d)) for d in row] for i, row in enumerate(dest)])
        ranked = np.where(fresh, qrows, -np.inf)
        pick = np.argmax(ranked, axis=1)
        out = np.where(fresh.any(axis=1), pick, acts)
        for i, node in enumerate(env.pos):
            self._memory.visit(i, int(node))
        return out


def make_variant_strategy(v: Variant, q: np.ndarray, cfg: QConfig) -> Strategy:
    """The executable strategy of variant ``v`` over trained ``q``."""
    base = LearnedPolicy(q, cfg, v.tie_break, v.loop_breaker, v.reassign, v.no_stay, v.back_off, v.wary)
    return Shielded(base) if v.shield else base


@dataclass(frozen=True)
class Setting:
    """Where scenarios come from: the paper map (``side`` 0) or fresh random maps."""

    name: str
    """Label in the outputs."""
    side: int = 0
    """Side of a random square map; 0 uses the paper map."""
    n_walls: int = 3
    """Random walls per map."""
    n_agents: int = 3
    """Fleet size."""
    n_tasks: int = 6
    """Tasks per scenario."""
    max_steps: int = 200
    """Step cap."""

    def sample(self, rng: np.random.Generator) -> Scenario:
        """One scenario (with a fresh map for random settings)."""
        if self.side:
            rows = random_map((self.side, self.side), self.n_walls, rng)
        else:
            rows = PAPER_MAP
        return sample_scenario(GridMap(rows), self.n_agents, self.n_tasks, rng)


PAPER_SETTING = Setting("paper-map")


def scaled_setting(side: int) -> Setting:
    """Random ``side``×``side`` maps scaled from the paper's 10×10 (3 walls, 3 agents, 6 tasks)."""
    f = side / 10
    return Setting(f"random-{side}x{side}", side=side, n_walls=round(3 * f),
                   n_agents=round(3 * f), n_tasks=round(6 * f), max_steps=20 * side)


@dataclass(frozen=True)
class StudyConfig:
    """One ablation or generalisation study."""

    variants: tuple[str, ...] = ABLATION_VARIANTS
    """PG-MARL variants (names in :data:`VARIANTS`)."""
    references: tuple[str, ...] = REFERENCES
    """Reference strategies run on the same scenarios."""
    seeds: int = 3
    """Training seeds (``seed``, ``seed`` + 1, …)."""
    seed: int = 0
    """First training seed."""
    episodes: int = 2500
    """Training episodes per seed."""
    tests: int = 50
    """Held-out test scenarios per seed and setting."""
    train_setting: Setting = PAPER_SETTING
    """Where training scenarios come from."""
    test_settings: tuple[Setting, ...] = (PAPER_SETTING,)
    """Where test scenarios come from."""
    q: QConfig = field(default_factory=QConfig)
    """Q-learning settings (state and sensing are overridden per variant)."""
    controls: bool = True
    """Beside every next-hop-sign variant, its no-learning control (``NAME:no-learning``): the same
    execution rules with the table replaced by "move where the next-hop sign points"."""

    def __post_init__(self) -> None:
        check_fields(self, seeds=Range(1, 1000), seed=SEED, episodes=COUNT, tests=COUNT)
        check_names(self, "variants", VARIANTS)
        if self.references:
            check_names(self, "references", ALL_STRATEGIES)


def _qconfig(cfg: StudyConfig, key: tuple) -> QConfig:
    """The Q-learning settings of a training key."""
    state_kind, sensing, _, shared, alpha_end = key
    return replace(cfg.q, episodes=cfg.episodes, state_kind=state_kind, sensing=sensing,
                   shared_table=shared, alpha_end=alpha_end, max_steps=cfg.train_setting.max_steps)


def _train(cfg: StudyConfig, key: tuple, seed: np.random.SeedSequence):
    qcfg = _qconfig(cfg, key)
    rewards = RewardConfig(shaping=key[2], gamma=qcfg.gamma)
    setting = cfg.train_setting
    if setting.side:
        def sampler(rng: np.random.Generator):
            s = setting.sample(rng)
            g = GridMap(s.map)
            return g.topology, g.nodes(s.agents), g.nodes(s.tasks)
    else:  # Setting.sample's draws on the paper map, as nodes: trained in one compiled call
        sampler = PoolSampler.largest_component(GridMap(PAPER_MAP).topology, setting.n_agents,
                                                setting.n_tasks)

    start = time.perf_counter()
    q, log = train(sampler, cfg.train_setting.n_agents, qcfg, rewards,
                   np.random.default_rng(seed), progress=False)
    return q, qcfg, time.perf_counter() - start, log


def _evaluate(strategy: Strategy, scenarios: list[Scenario], setting: Setting,
              eval_seeds: list[np.random.SeedSequence]) -> list[dict]:
    rows = []
    for i, s in enumerate(scenarios):
        g = GridMap(s.map)
        rec = run_episode(strategy, g.topology, g.nodes(s.agents), g.nodes(s.tasks),
                          np.random.default_rng(eval_seeds[i]), setting.max_steps)
        rows.append({"iteration": i, **rec.metrics(),
                     "vetoes": getattr(strategy, "vetoes", 0),
                     "yields": getattr(strategy, "yields", 0),
                     **(strategy.stats() if hasattr(strategy, "stats") else {})})
    return rows


@dataclass
class StudyReport:
    """Per-episode records of a study (``ablation.csv``) and its training runs."""

    config: StudyConfig
    records: pd.DataFrame
    training: pd.DataFrame
    title: str
    _seed_level: list | None = field(default=None, init=False, repr=False, compare=False)

    def seed_level(self) -> list[tuple[str, pd.DataFrame, pd.DataFrame]]:
        """Per setting: its records and :func:`pgmarl_sumo.analysis.stats.seed_level` of success, total steps
        and collisions by variant (computed once per report: the table and the figures share it)."""
        from pgmarl_sumo.analysis.stats import seed_level

        if self._seed_level is None:
            metrics = ["success", "total_steps", "collisions"]
            self._seed_level = [(setting, df, seed_level(df, "variant", metrics))
                                for setting, df in self.records.groupby("setting", sort=False)]
        return self._seed_level

    def table(self) -> pd.DataFrame:
        """Per setting and variant: success, total steps, collisions across seeds, and ratios."""
        from pgmarl_sumo.analysis.stats import ratio_to

        out = []
        for setting, df, stats in self.seed_level():
            wide = pd.DataFrame({"variant": df["variant"].drop_duplicates().to_list()})
            for metric in ("success", "total_steps", "collisions"):
                m = stats[stats["metric"] == metric].set_index("variant")
                wide[f"{metric}_mean"] = wide["variant"].map(m["mean"])
                wide[f"{metric}_ci_low"] = wide["variant"].map(m["ci_low"])
                wide[f"{metric}_ci_high"] = wide["variant"].map(m["ci_high"])
                for col in ("iqm", "iqm_ci_low", "iqm_ci_high"):
                    wide[f"{metric}_{col}"] = wide["variant"].map(m[col])
            with_bound = df
            if "steps_bound" in df:
                b = df.drop_duplicates(["seed", "iteration"]).dropna(subset=["steps_bound"])
                b = b.assign(variant=BOUND, total_steps=b["steps_bound"], decisions=b["steps_bound"],
                             makespan=b["makespan_bound"])
                with_bound = pd.concat([df, b], ignore_index=True)
            for metric, base in GAPS:
                if base in set(with_bound["variant"]):
                    r = ratio_to(with_bound, "variant", metric, base, pair_on=["seed", "iteration"], ci=False)
                    wide[f"{metric.removeprefix('total_')}_vs_{base}"] = wide["variant"].map(
                        r.set_index("variant")["ratio"])
            if "hungarian-bfs" in set(df["variant"]):
                r = ratio_to(df, "variant", "total_steps", "hungarian-bfs",
                             pair_on=["seed", "iteration"], stat="median", ci=False)
                wide["median_steps_vs_hungarian-bfs"] = wide["variant"].map(
                    r.set_index("variant")["ratio"])
            wide.insert(0, "setting", setting)
            wide["n_seeds"] = wide["variant"].map(m["n"])
            out.append(wide)
        return pd.concat(out, ignore_index=True)

    def shield_cost(self) -> pd.DataFrame:
        """Each strategy run with and without the shield: paired total-steps ratio and both
        collision and success means (all episodes and seeds pooled)."""
        from pgmarl_sumo.analysis.stats import ratio_to

        names = list(self.records["variant"].drop_duplicates())
        pairs = [(n, n.removesuffix("+shield")) for n in names
                 if n.endswith("+shield") and n.removesuffix("+shield") in names]
        for n in names:
            if n in VARIANTS and VARIANTS[n].shield:
                plain = [m for m in names
                         if m in VARIANTS and VARIANTS[m] == replace(VARIANTS[n], shield=False)]
                pairs += [(n, m) for m in plain if (n, m) not in pairs]
        rows = []
        for setting, df in self.records.groupby("setting", sort=False):
            for shielded, plain in pairs:
                sub = df[df["variant"].isin([shielded, plain])]
                r = ratio_to(sub, "variant", "total_steps", plain, pair_on=["seed", "iteration"], ci=False)
                mean = sub.groupby("variant")[["success", "collisions"]].mean()
                rows.append({"setting": setting, "shielded": shielded, "without": plain,
                             "n pairs": int(r.set_index("variant").at[shielded, "n"]),
                             "steps ratio": float(r.set_index("variant").at[shielded, "ratio"]),
                             "success with": mean.at[shielded, "success"],
                             "success without": mean.at[plain, "success"],
                             "collisions with": mean.at[shielded, "collisions"],
                             "collisions without": mean.at[plain, "collisions"]})
        return pd.DataFrame(rows)

    def summary(self) -> str:
        """``summary.md``: the design, the variant table and the shield's cost."""
        from pgmarl_sumo.analysis.markdown import table as md_table

        cfg = self.config
        tab = self.table()
        shown = pd.DataFrame({
            "setting": tab["setting"],
            "variant": tab["variant"],
            "success [95% CI]": [_ci(r, "success", ".1%", "mean") for r in tab.itertuples()],
            "total steps IQM [95% CI]": [_ci(r, "total_steps", ".1f") for r in tab.itertuples()],
            "collisions IQM [95% CI]": [_ci(r, "collisions", ".2f") for r in tab.itertuples()],
        })
        for col in [c for c in tab.columns if "_vs_" in c]:
            shown[col.replace("median_steps_vs_", "median steps ÷ ").replace(
                "decisions_vs_", "sum of costs ÷ ").replace("_vs_", " ÷ ")] = tab[col]
        shown["seeds"] = tab["n_seeds"]
        per_v = self.records.groupby(["setting", "variant"], sort=False)[
            ["vetoes", "yields"]].mean().reset_index()
        planners = "No planner rows."
        if "plan_s" in self.records.columns:
            cols = ["legs", "bounded_legs", "partial_legs", "fallback_legs", "plan_s"]
            per_p = self.records.dropna(subset=["plan_s"]).groupby(
                ["setting", "variant"], sort=False)[cols].mean().reset_index()
            per_p["plan_s"] *= 1000
            planners = md_table(per_p.rename(columns={"plan_s": "plan ms"}), floatfmt=".2f")
        lines = [
            f"# {self.title}", "",
            f"{cfg.seeds} training seeds × {cfg.tests} held-out test scenarios per setting "
            f"(the same scenarios for every variant), {cfg.episodes} training episodes on "
            f"`{cfg.train_setting.name}`. Success: mean of the per-seed success rates; IQM: "
            "interquartile mean over every (seed, scenario) episode; both with a 95% percentile "
            "bootstrap CI resampling whole seeds (`pgmarl_sumo.analysis.stats.seed_level`; n/a with one "
            "seed). `steps ÷ X`: mean total steps "
            "over the mean of X on the same (seed, scenario) pairs (failed episodes count "
            "their steps up to the cap); `median steps ÷ X` the same with medians. "
            "Collisions are blocked moves (static + agent).", "",
            "Variants (one factor at a time from `paper`, then combinations):", "",
            *[f"- `{n}`: {_describe(variant(n))}" for n in cfg.variants], "",
            md_table(shown, floatfmt=".3f"), "",
            "Optimality gap: `÷ hungarian-cbs` compares each row with the same Hungarian assignments "
            "planned jointly by conflict-based search (minimum sum of costs per leg, collision-free), "
            "beside the ratios to `hungarian-bfs`. `÷ lower-bound` divides by what no execution of the "
            "scenario can beat, collisions ignored (the best split of the tasks among the agents and "
            "visiting order, `pgmarl_sumo.allocation.bounds`; n/a past 12 tasks): an upper bound on the "
            "distance from the optimum. Sum of costs: agent-steps spent holding a target — moving, waiting "
            "or blocked (the `decisions` column).",
            "",
            "## Planners (per episode)", "",
            planners, "",
            "## Cost of the shield (same strategy with and without)", "",
            md_table(self.shield_cost(), floatfmt=".3f"), "",
            "## Shield activity (per episode)", "",
            md_table(per_v, floatfmt=".2f"), "",
            "## Training", "",
            md_table(self.training, floatfmt=".2f"), "",
        ]
        return "\n".join(lines)

    def figures(self) -> dict:
        """Bar charts (CI across seeds) of success (mean), total steps and collisions (IQM) per setting."""
        from pgmarl_sumo.analysis.figures import ablation_bars

        figs = {}
        for setting, _, stats in self.seed_level():
            for metric in ("success", "total_steps", "collisions"):
                fig = ablation_bars(stats, metric, title=f"{setting}: {metric.replace('_', ' ')}",
                                    stat="mean" if metric == "success" else "iqm")
                for label in fig.axes[0].get_xticklabels():
                    label.set(rotation=40, ha="right")
                figs[f"ablation_{setting}_{metric}"] = fig
        return figs

    def save(self, out: str | Path, *, overwrite: bool = True) -> Path:
        """Write ``ablation.csv``, ``training.csv``, ``table.csv``, ``summary.md``, figures and report.html
        (atomically)."""
        import json

        from pgmarl_sumo.analysis.html import write_report

        out = Path(out)
        with atomic_dir(out, manifest_of("ablate", title=self.title), overwrite=overwrite) as tmp:
            self.records.to_csv(tmp / "ablation.csv", index=False)
            self.training.to_csv(tmp / "training.csv", index=False)
            self.table().to_csv(tmp / "table.csv", index=False)
            (tmp / "config.json").write_text(json.dumps(asdict(self.config), indent=1))
            for stem, fig in self.figures().items():
                fig.savefig(tmp / f"{stem}.png", dpi=110)
            (tmp / "summary.md").write_text(self.summary())
            write_report(tmp)
        return out


def _ci(row, metric: str, fmt: str, stat: str = "iqm") -> str:
    from pgmarl_sumo.analysis.markdown import interval

    cols = ("mean", "ci_low", "ci_high") if stat == "mean" else ("iqm", "iqm_ci_low", "iqm_ci_high")
    value, low, high = (getattr(row, f"{metric}_{s}") for s in cols)
    return interval(value, low, high, row.n_seeds, fmt)


def _describe(v: Variant) -> str:
    base = Variant()
    diff = {k: val for k, val in asdict(v).items() if asdict(base)[k] != val}
    return ", ".join(f"{k}={val}" for k, val in diff.items()) or "the paper's setup"


@dataclass(frozen=True)
class SeedJob:
    """Part ``part`` of ``parts`` of one training seed of a study (a contiguous share of the evaluated
    strategies, the Q-tables they need trained): plain data, so a worker process can run it."""

    cfg: StudyConfig
    seed: int
    part: int = 0
    parts: int = 1


def evaluated(cfg: StudyConfig) -> list[tuple[str, str | None, bool]]:
    """``(name, variant, no_learning)`` of every strategy a study evaluates, in report order: the
    variants, their no-learning controls, the references (variant None)."""
    return ([(n, n, False) for n in cfg.variants]
            + [(f"{n}{NO_LEARNING_SUFFIX}", n, True) for n in cfg.variants
               if cfg.controls and variant(n).state_kind == "next-hop-sign"]
            + [(n, None, False) for n in cfg.references])


def study_seed(job: SeedJob) -> dict:
    """Train the Q-tables of one seed that its part needs and evaluate the part's strategies on the
    seed's scenarios; returns the ``records`` and ``training`` frames."""
    cfg, seed = job.cfg, job.seed
    every = evaluated(cfg)
    named = every[job.part * len(every) // job.parts:(job.part + 1) * len(every) // job.parts]
    rows, training = [], []
    seq_train, seq_tests, seq_eval = np.random.SeedSequence(seed).spawn(3)
    tables = {}
    for _, name, control in named:  # a no-learning control needs its variant's settings, not its table
        key = None if name is None or control else variant(name).training_key()
        if key is not None and key not in tables:
            q, qcfg, secs, log = _train(cfg, key, seq_train)
            tables[key] = (q, qcfg)
            tail = log.tail(100)
            training.append({"state": key[0], "sensing": key[1], "shaping": key[2],
                             "shared_table": key[3], "alpha_end": key[4], "seed": seed, "train_s": secs,
                             "last100_success": tail["success"].mean(),
                             "last100_steps": tail["total_steps"].mean()})
    hop = np.eye(5)[sign_actions()][None]
    for setting, seq_set in zip(cfg.test_settings, seq_tests.spawn(len(cfg.test_settings)), strict=True):
        rng = np.random.default_rng(seq_set)
        scenarios = [setting.sample(rng) for _ in range(cfg.tests)]
        bounds = [dict(zip(("steps_bound", "makespan_bound"), s.bounds(), strict=True)) for s in scenarios]
        eval_seeds = seq_eval.spawn(cfg.tests)
        strategies = []
        for label, name, control in named:
            if name is None:
                strategies.append((label, make_strategy(label)))
                continue
            key = variant(name).training_key()
            if control:
                strategies.append((label, make_variant_strategy(variant(name), hop, _qconfig(cfg, key))))
            else:
                strategies.append((label, make_variant_strategy(variant(name), *tables[key])))
        for label, strategy in strategies:
            for r in _evaluate(strategy, scenarios, setting, eval_seeds):
                rows.append({"setting": setting.name, "variant": label, "seed": seed, **r,
                             **bounds[r["iteration"]]})
    return {"records": pd.DataFrame(rows), "training": pd.DataFrame(training)}


def run_study(cfg: StudyConfig, title: str = "PG-MARL ablation", *, progress: bool = False,
              workers: int = 1, backend: str = "local", address: str | None = None) -> StudyReport:
    """Train every needed Q-table per seed and evaluate variants and references.

    With ``workers`` > 1 (or ``backend`` "ray") the seeds, each split into parts
    of its strategies, run as jobs of :func:`pgmarl_sumo.runs.backends.run_all`; the
    records are the same either way.
    """
    from pgmarl_sumo.runs.backends import run_all

    parts = 1 if workers <= 1 else min(len(evaluated(cfg)), -(-2 * workers // cfg.seeds))
    jobs = [SeedJob(cfg, s, p, parts) for s in range(cfg.seed, cfg.seed + cfg.seeds) for p in range(parts)]
    results = run_all(study_seed, jobs, [f"seed-{j.seed}-part-{j.part}" for j in jobs], workers=workers,
                      backend=backend, address=address, progress=progress, desc="seeds")
    order = {s.name: i for i, s in enumerate(cfg.test_settings)}
    records = pd.concat([r["records"] for r in results], ignore_index=True).sort_values(
        ["seed", "setting"], key=lambda c: c.map(order) if c.name == "setting" else c, kind="stable",
        ignore_index=True)
    training = pd.concat([r["training"] for r in results], ignore_index=True).drop_duplicates(
        ["seed", "state", "sensing", "shaping", "shared_table", "alpha_end"], ignore_index=True)
    return StudyReport(cfg, records, training, title)


def generalisation_config(seeds: int = 3, episodes: int = 2500, tests: int = 50,
                          variants: tuple[str, ...] = GENERALISATION_VARIANTS) -> StudyConfig:
    """Train on random 10×10 maps; test on the paper map and random 10×10, 20×20, 40×40."""
    return StudyConfig(variants=variants, seeds=seeds, episodes=episodes, tests=tests,
                       train_setting=scaled_setting(10),
                       test_settings=(PAPER_SETTING, *(scaled_setting(s) for s in (10, 20, 40))))
