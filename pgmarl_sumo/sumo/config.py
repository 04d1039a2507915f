"""A run's configuration and what it draws: :class:`RunConfig`, the checks before anything runs
(:func:`prepare`), the episodes every strategy shares (:func:`plan_episodes`) and their jobs
(:func:`episode_jobs`).

It sits below :mod:`pgmarl_sumo.runs.sumo_run` (which trains policies and reports) so that what runs SUMO
episodes of its own — the PettingZoo env, training in SUMO — can build on the same configuration.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from pgmarl_sumo.core.closures import Closure, ClosureSchedule
from pgmarl_sumo.core.errors import InputError, InputWarning
from pgmarl_sumo.core.jobkeys import KEYED_WHEN_SET, job_key, scratch_dir
from pgmarl_sumo.core.policy_file import load_policy
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.registry import STRATEGIES, default_names, strategy_names
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.validation import (
    NON_NEGATIVE_TIME,
    SEED,
    Range,
    check_fields,
    check_names,
    coerce,
    fail,
)
from pgmarl_sumo.sumo.adapter import FLEET_VCLASS, SumoNetwork, config_files, load_network, net_file_of
from pgmarl_sumo.sumo.arrivals import Arrivals, Hotspots, sample_arrivals
from pgmarl_sumo.sumo.fleet_def import check_depots, read_vtype
from pgmarl_sumo.sumo.history import HISTORY_EPISODES, history_seeds
from pgmarl_sumo.sumo.job import EpisodeSettings, Job
from pgmarl_sumo.sumo.preflight import check_scenario
from pgmarl_sumo.sumo.rerouters import load_closures, sumocfg_closures
from pgmarl_sumo.sumo.streets import STREET, expand_streets
from pgmarl_sumo.sumo.sumo_options import owned_problem
from pgmarl_sumo.sumo.tasks import Task, read_tasks, sample_points, sample_tasks
from pgmarl_sumo.sumo.worksites import Worksites
from pgmarl_sumo.sumo_nets import DEFAULT_SCENARIO, example_schedule, resolve_scenario

SUMO_STRATEGIES: tuple[str, ...] = strategy_names("sumo")


#: How ``run`` and ``train`` learn a SUMO policy: the ablation's best variant (next-hop-sign,
#: teammate sensing, α decaying from 0.1 to 0.01).
SUMO_TRAINING = QConfig(state_kind="next-hop-sign", sensing="static+teammates", alpha_end=0.01)


@dataclass(frozen=True)
class RunConfig(EpisodeSettings):
    """One ``run``: the scenario, the fleet, the strategies, the closures, and how its episodes are played
    (:class:`~pgmarl_sumo.sumo.job.EpisodeSettings`)."""

    scenario: str | Path = DEFAULT_SCENARIO
    """The ``.sumocfg``, or a bundled scenario's name (its own background traffic and static closures are
    used)."""
    fleet: int = 3
    """Inspection vehicles N."""
    tasks: int = 6
    """Tasks M drawn per episode (ignored with ``tasks_file``)."""
    tasks_file: Path | None = None
    """A tasks CSV ``task_id,edge,pos,service_s[,release_s]`` used in every episode."""
    arrivals: str = "none"
    """How the episode's tasks arrive: ``none`` (all known at the start) or ``poisson:RATE_PER_HOUR`` (the
    ``tasks`` requests arrive by a Poisson process of that rate)."""
    hotspots: str = "none"
    """With ``arrivals``: ``K[:RADIUS_M]`` places each request within RADIUS_M (default 300) of one of K
    centres fixed per scenario (``none``: anywhere)."""
    worksites: str = "none"
    """Works at recurring sites: ``K:P:START-END`` closes each of K sites chosen from the network (the
    streets whose closure lengthens shortest paths most) with probability P per episode from START to END
    s after the begin, on top of the runtime closures (``none``: no works)."""
    strategies: tuple[str, ...] = default_names("sumo")
    """Strategies to run, each on the same tasks, depots and closures."""
    closures: tuple[Closure, ...] | None = None
    """Temporary closures injected at run time; None: the scenario's example schedule, the
    ``closures.csv`` beside its ``.sumocfg`` (the bundled scenarios have one), or none without one. A
    target ``street:NAME`` closes every edge of a street, both directions
    (:mod:`pgmarl_sumo.sumo.streets`)."""
    depots: tuple[tuple[str, float | None], ...] = ()
    """Fixed (edge, pos) start points, one per vehicle (pos None: mid-edge; default: drawn per episode)."""
    policy: Path | None = None
    """A trained policy file; without one a policy is trained on the scenario first."""
    training: Literal["grid", "sumo"] = "grid"
    """Where a policy is trained when none is given: on the scenario's Topology in the grid world
    (``grid``, seconds), or on SUMO rollouts of the scenario (``sumo``, ``train --in-sumo``: one
    SUMO episode per training episode, so set ``--train-episodes`` to a few hundred); ``pgmarl`` learns
    beside the yielding rule, ``pgmarl-learned-yield`` without it."""
    episodes: int = 5
    """Episodes per strategy."""
    seed: int = 0
    """Master seed: tasks, depots, SUMO ``--seed`` and tie-breaking derive from it."""
    begin_s: float | None = None
    """SUMO time to start at instead of the scenario's ``begin``."""
    sumo_args: tuple[str, ...] = ()
    """Extra SUMO options, passed through (the pre-flight checks them); the options the runner sets (seed,
    times, scale, safety checks) and every option that writes a file are refused
    (:mod:`~pgmarl_sumo.sumo.sumo_options`)."""
    service_s: float = 30.0
    """Inspection time at a sampled task (s)."""
    q: QConfig = field(default_factory=lambda: SUMO_TRAINING)
    """Q-learning of the policy trained when none is given."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Rewards of the policy trained when none is given."""
    workers: int = 0
    """Worker processes (0: one per core)."""
    vclass: str = FLEET_VCLASS
    """vClass of the fleet (a ``vtype_file``'s own vClass replaces it)."""
    vtype_file: Path | None = None
    """A SUMO additional file defining the fleet's one vType (default: SUMO's default car)."""
    sumo_shaping: Literal["none", "paper", "ng"] = field(default="none", repr=False, metadata=KEYED_WHEN_SET)
    """Potential-based reward shaping of training in SUMO (``training = "sumo"``, ``train --in-sumo``):
    per decision ``paper`` pays η·(d − d′), ``ng`` η·(d − γ·d′), with d the free-flow travel time (s)
    from the vehicle's edge to its target under the true closures (0 once the leg ends), η
    ``rewards.eta`` and γ ``q.gamma``; ``none`` pays no shaping (the grid's is ``rewards.shaping``)."""

    def __post_init__(self) -> None:
        check_fields(self, fleet=Range(1, 200), tasks=Range(1, 10_000), episodes=Range(1, 100_000),
                     seed=SEED, service_s=NON_NEGATIVE_TIME, workers=Range(0, 1024))
        super().__post_init__()
        check_names(self, "strategies", SUMO_STRATEGIES)
        weighted = [s for s in self.strategies if STRATEGIES[s].completion_only]
        if weighted and self.objective != "completion":
            fail(self, "objective", f"{weighted[0]} weighs where its plan leaves vehicles, which only the "
                 "completion objective sums: give completion")
        for name, parse in (("arrivals", Arrivals.parse), ("hotspots", Hotspots.parse),
                            ("worksites", Worksites.parse)):
            try:
                parse(getattr(self, name))
            except ValueError as exc:
                fail(self, name, str(exc))
        if self.hotspots != "none" and self.arrivals == "none":
            fail(self, "hotspots", "places requests that arrive: give arrivals too")
        if self.tasks_file is not None and self.arrivals != "none":
            fail(self, "arrivals", "a tasks file gives its own release times (release_s)")
        if self.sumo_args and (problem := owned_problem(self.sumo_args)):
            fail(self, "sumo_args", problem)
        try:
            scenario = resolve_scenario(self.scenario)
        except InputError as exc:
            fail(self, "scenario", str(exc))
        object.__setattr__(self, "scenario", scenario)
        if self.closures is None:
            example = example_schedule(scenario)
            object.__setattr__(self, "closures", tuple(load_closures(example)) if example else ())
        if not all(isinstance(c, Closure) for c in self.closures):
            fail(self, "closures", "must be Closure objects")
        if any(c.target.startswith(STREET) for c in self.closures):  # both directions, every edge of it
            object.__setattr__(self, "closures", expand_streets(self.closures, net_file_of(scenario)))
        try:
            depots = tuple((str(e), None if p is None else coerce(p, float, NON_NEGATIVE_TIME))
                           for e, p in self.depots)
        except (TypeError, ValueError):
            fail(self, "depots", "must be (edge, pos) pairs with pos a finite number ≥ 0")
        object.__setattr__(self, "depots", depots)
        if depots and len(depots) != self.fleet:
            fail(self, "depots", f"{len(depots)} given for a fleet of {self.fleet}")
        if self.rewards.gamma != self.q.gamma:
            fail(self, "rewards", f"gamma {self.rewards.gamma:g} differs from q.gamma {self.q.gamma:g}")


def resolve_closures(cfg: RunConfig, network: SumoNetwork) -> tuple[ClosureSchedule, ClosureSchedule]:
    """(runtime, static) closure schedules, validated against the network."""
    runtime = ClosureSchedule.from_objects(cfg.closures).validate(network)
    static = sumocfg_closures(cfg.scenario).validate(network)
    return runtime, static


def check_open_at_start(runtime: ClosureSchedule, static: ClosureSchedule, network: SumoNetwork,
                        begin_s: float) -> None:
    """Refuse schedules that close every edge the fleet can use when the episodes begin: no task or depot
    could be served (an episode would report its unreachable tasks as done at makespan 0)."""
    both = runtime + static
    if network.topology.n_arcs and both.closed_mask(network, begin_s).all():
        sources = list(dict.fromkeys(c.source for c in both.active(begin_s)))  # the run's own first
        raise InputError(f"{', '.join(sources[:2])}{' and others' if len(sources) > 2 else ''}: every edge "
                         f"the fleet can use is closed at the start ({begin_s:g} s): no open edge for tasks "
                         "or depots")


def plan_episodes(cfg: RunConfig, network: SumoNetwork, static: ClosureSchedule,
                  depots: tuple[tuple[str, float], ...] = (), seeds: np.random.SeedSequence | None = None):
    """Per episode: (SUMO seed, tasks, depots), the same for every strategy; episode e is child e of
    ``seeds`` (default: the run's seed)."""
    static.apply(network, 0.0)
    fixed = read_tasks(cfg.tasks_file, network) if cfg.tasks_file else None
    arrivals, hotspots = Arrivals.parse(cfg.arrivals), Hotspots.parse(cfg.hotspots)
    out = []
    for child in (seeds or np.random.SeedSequence(cfg.seed)).spawn(cfg.episodes):
        rng = np.random.default_rng(child)
        sumo_seed = int(rng.integers(0, 2**31 - 1))
        tasks = fixed or (sample_arrivals(network, cfg.tasks, arrivals, hotspots, rng, cfg.service_s)
                          if arrivals else sample_tasks(network, cfg.tasks, rng, cfg.service_s))
        starts = depots or sample_points(network, cfg.fleet, rng, exclude={t.edge for t in tasks})
        out.append((sumo_seed, tuple(tasks), tuple(starts)))
    return out


def warn_outside(runtime: ClosureSchedule, begin_s: float, end_s: float) -> None:
    """An :class:`~pgmarl_sumo.core.errors.InputWarning` per runtime closure outside the simulated time
    ``[begin_s, end_s)``: it is never applied."""
    for c in runtime:
        if c.begin_s >= end_s or c.end_s <= begin_s:
            warnings.warn(InputWarning(f"{c.source}: closure of {c.target!r} at {c.begin_s:g}–{c.end_s:g} s "
                                       f"is outside the simulated time {begin_s:g}–{end_s:g} s: never "
                                       "applied"), stacklevel=2)


@dataclass
class Prepared:
    """A checked :class:`RunConfig`: its network, closures and per-episode plans (nothing written yet)."""

    cfg: RunConfig
    network: SumoNetwork
    begin_s: float
    vtype: str | None
    vclass: str
    own_additional: tuple[str, ...]
    fleet_files: tuple[str, ...]
    runtime: ClosureSchedule
    static: ClosureSchedule
    plans: list


def prepare(cfg: RunConfig) -> Prepared:
    """Load and check the scenario (SUMO pre-flight included), closures and depots; draw the episodes."""
    if cfg.gui and not os.environ.get("DISPLAY"):
        raise InputError("--gui: no display found (DISPLAY is not set); run without --gui, or under xvfb-run")
    if cfg.policy is not None:
        load_policy(cfg.policy)  # a bad file is refused whether or not a learned strategy drives with it
    vtype, vclass = read_vtype(cfg.vtype_file) if cfg.vtype_file else (None, cfg.vclass)
    network = load_network(cfg.scenario, vclass=vclass)
    own_additional = tuple(str(p.resolve()) for p in config_files(cfg.scenario, "additional-files"))
    fleet_files = (str(Path(cfg.vtype_file).resolve()),) if cfg.vtype_file else ()
    begin = ("--begin", f"{cfg.begin_s:g}") if cfg.begin_s is not None else ()
    # SUMO must load it (with the fleet's vType) before any training or worker starts
    scale = ("--scale", f"{cfg.demand:g}") if cfg.demand != 1.0 else ()
    info = check_scenario(cfg.scenario, (*cfg.sumo_args, *begin, *scale, *(
        ("--additional-files", ",".join(own_additional + fleet_files)) if fleet_files else ())))
    if info.mesosim:
        where = "--sumo-args" if any("meso" in a for a in cfg.sumo_args) else str(cfg.scenario)
        raise InputError(f"{where}: mesosim: the fleet's edge-by-edge routes and service stops need SUMO's "
                         "microscopic model (a mesoscopic run loses every fleet vehicle); run without it")
    depots = check_depots(cfg.depots, network)
    runtime, static = resolve_closures(cfg, network)
    warn_outside(runtime, info.begin_s, info.begin_s + cfg.horizon_s)
    check_open_at_start(runtime, static, network, info.begin_s)
    plans = plan_episodes(cfg, network, static, depots)
    return Prepared(cfg, network, info.begin_s, vtype, vclass, own_additional, fleet_files, runtime, static,
                    plans)


def request_history(prepared: Prepared, training_seed: int | None = None) -> tuple[Task, ...]:
    """Every request of the training episodes of ``training_seed`` (default: the run's seed;
    :mod:`pgmarl_sumo.sumo.history`)."""
    cfg = replace(prepared.cfg, episodes=HISTORY_EPISODES)
    seed = cfg.seed if training_seed is None else training_seed
    plans = plan_episodes(cfg, prepared.network, prepared.static, seeds=history_seeds(seed))
    return tuple(task for _, tasks, _ in plans for task in tasks)


def episode_jobs(prepared: Prepared, work: Path, policies: dict[str, Path]) -> tuple[list[Job], list[str]]:
    """One job per (strategy, episode) with its key, scratch folders in ``work``; each learned strategy
    drives with its file of ``policies``."""
    # the controllers: not for the CLI's help
    from pgmarl_sumo.sumo.strategies import training_seed, uses_history, uses_process

    cfg, runtime = prepared.cfg, prepared.runtime
    additional = prepared.own_additional + prepared.fleet_files if prepared.fleet_files else ()
    shas = {s: hashlib.sha256(p.read_bytes()).hexdigest() for s, p in policies.items()}
    settings = vars(cfg.settings())
    seeds = {s: training_seed(s) for s in cfg.strategies if uses_history(s)}
    histories = {seed: request_history(prepared, seed) for seed in set(seeds.values())}
    works = Worksites.parse(cfg.worksites)
    sites = works.sites(prepared.network) if works else []
    jobs, keys = [], []
    for e, (seed, tasks, depots) in enumerate(prepared.plans):
        closures = tuple(runtime) + (works.draw(sites, cfg.seed, e, prepared.begin_s) if works else ())
        for s in cfg.strategies:
            job = Job(**settings, strategy=s, episode=e, seed=seed, sumocfg=str(cfg.scenario), tasks=tasks,
                      depots=depots, closures=closures, static_closures=tuple(prepared.static),
                      begin_s=prepared.begin_s, extra_args=cfg.sumo_args, additional_files=additional,
                      vclass=prepared.vclass, vtype=prepared.vtype, out_dir="",
                      history=histories[seeds[s]] if s in seeds else (),
                      **({"arrivals": cfg.arrivals, "hotspots": cfg.hotspots} if uses_process(s) else {}))
            key = job_key(f"{s}-{e}", job, shas.get(s))
            jobs.append(replace(job, out_dir=str(scratch_dir(work, key)),
                                policy_file=str(policies[s].resolve()) if s in policies else None))
            keys.append(key)
    return jobs, keys
