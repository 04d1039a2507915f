"""The grid experiments' configurations: the ``paper`` run (:class:`PaperConfig`), the ablation's
PG-MARL variants (:data:`VARIANTS`), where test scenarios come from (:class:`Setting`) and a study
(:class:`StudyConfig`).

They live apart from the code that runs them (:mod:`pgmarl_sumo.runs.paper`,
:mod:`pgmarl_sumo.runs.ablation`, which export them too), so that ``paper --help`` and
``ablate --help`` build their options from these dataclasses without loading the compiled kernel,
scipy or pandas. ``docs/grid.md`` gives the protocol.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.observation import Sensing, StateKind
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.registry import PAPER_STRATEGIES, grid_strategy_names
from pgmarl_sumo.core.rewards import RewardConfig, Shaping
from pgmarl_sumo.core.validation import COUNT, MAX_MAP_SIDE, SEED, Range, check_fields, check_names, fail
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, Scenario, random_map, sample_scenario, validate_map

if TYPE_CHECKING:
    from pgmarl_sumo.grid.fleet import Reassign

#: every strategy name the grid knows (each also behind the shield)
ALL_STRATEGIES: tuple[str, ...] = grid_strategy_names()


TieBreak = Literal["random", "first"]
#: centralised or baseline strategies run on the same scenarios as every variant
REFERENCES: tuple[str, ...] = ("hungarian-bfs", "hungarian-bfs+shield", "hungarian-pp", "hungarian-cbs",
                               "vrp-cbs", "greedy")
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
    strategies: tuple[str, ...] = PAPER_STRATEGIES
    """Strategies to evaluate."""
    reference: str | None = "hungarian-cbs"
    """Collision-free planner run on the same test scenarios for the optimality gap, beside
    ``vrp-cbs`` (its legs to a sequence plan's targets) (``reference.csv``; not in ``eval.csv``, the
    figures or the claims); None: none."""
    q: QConfig = field(default_factory=QConfig)
    """Q-learning settings."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights and shaping form."""
    variant: str | None = None
    """An ablation variant (``pgmarl-sumo ablate``) run as pgmarl: its state, sensing, shaping, table
    sharing and α decay replace those of q and rewards, and its execution rules (tie-breaking, loop
    breaker, back-off, shield) apply."""

    def __post_init__(self) -> None:
        check_fields(self, n_agents=Range(1, 1000), n_tasks=Range(1, 1000), tests=COUNT, max_steps=COUNT,
                     seed=SEED)
        object.__setattr__(self, "map", tuple(self.map))
        try:
            validate_map(self.map)
        except InputError as exc:
            fail(self, "map", str(exc).removeprefix("map: "))
        if max(len(self.map), len(self.map[0])) > MAX_MAP_SIDE:
            fail(self, "map", f"sides over {MAX_MAP_SIDE} are not supported")
        check_names(self, "strategies", ALL_STRATEGIES)
        if self.rewards.gamma != self.q.gamma:
            fail(self, "rewards", f"gamma {self.rewards.gamma:g} differs from q.gamma {self.q.gamma:g}")
        if self.variant is not None:
            if self.variant not in VARIANTS:
                fail(self, "variant", f"unknown {self.variant!r}; valid: {', '.join(VARIANTS)}")
            v = VARIANTS[self.variant]
            object.__setattr__(self, "q", replace(self.q, state_kind=v.state_kind, sensing=v.sensing,
                                                  shared_table=v.shared_table, alpha_end=v.alpha_end))
            object.__setattr__(self, "rewards", replace(self.rewards, shaping=v.shaping))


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


def generalisation_config(seeds: int = 3, episodes: int = 2500, tests: int = 50,
                          variants: tuple[str, ...] = GENERALISATION_VARIANTS) -> StudyConfig:
    """Train on random 10×10 maps; test on the paper map and random 10×10, 20×20, 40×40."""
    return StudyConfig(variants=variants, seeds=seeds, episodes=episodes, tests=tests,
                       train_setting=scaled_setting(10),
                       test_settings=(PAPER_SETTING, *(scaled_setting(s) for s in (10, 20, 40))))
