"""pgmarl-sumo: PG-MARL inspection-fleet scheduling on grids and SUMO districts.

The public API. Its rooms are :mod:`~pgmarl_sumo.core` (what both worlds share),
:mod:`~pgmarl_sumo.grid` (the paper's grid), :mod:`~pgmarl_sumo.sumo` (SUMO),
:mod:`~pgmarl_sumo.runs` (experiments and their outputs) and :mod:`~pgmarl_sumo.cli`.
Names are imported on first use, so ``import pgmarl_sumo`` loads neither SUMO nor
pandas nor matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: public name → module that defines it
_EXPORTS: dict[str, str] = {
    **dict.fromkeys(("Closure", "ClosureSchedule"), "pgmarl_sumo.core.closures"),
    "InputError": "pgmarl_sumo.core.errors",
    "encode": "pgmarl_sumo.core.observation",
    **dict.fromkeys(("load_policy", "save_policy"), "pgmarl_sumo.core.policy_file"),
    "Potentials": "pgmarl_sumo.core.potentials",
    **dict.fromkeys(("QConfig", "QTable"), "pgmarl_sumo.core.qtable"),
    **dict.fromkeys(("STRATEGIES", "strategy_names"), "pgmarl_sumo.core.registry"),
    "RewardConfig": "pgmarl_sumo.core.rewards",
    **dict.fromkeys(("ACTIONS", "Topology"), "pgmarl_sumo.core.topology"),
    **dict.fromkeys(("EpisodeRecord", "run_episode"), "pgmarl_sumo.grid.episode"),
    **dict.fromkeys(("FleetEnv", "StepOutcome"), "pgmarl_sumo.grid.fleet"),
    **dict.fromkeys(("PAPER_MAP", "GridMap", "Scenario", "ScenarioError", "load_scenarios", "random_map",
                     "sample_scenario"), "pgmarl_sumo.grid.maps"),
    "resolve": "pgmarl_sumo.grid.moves",
    **dict.fromkeys(("HungarianCBS", "HungarianPP"), "pgmarl_sumo.grid.planned"),
    "reward_terms": "pgmarl_sumo.grid.rewards",
    "Shielded": "pgmarl_sumo.grid.shield",
    **dict.fromkeys(("QPolicy", "make_strategy"), "pgmarl_sumo.grid.strategies"),
    "Strategy": "pgmarl_sumo.grid.strategy",
    "train": "pgmarl_sumo.grid.training",
    **dict.fromkeys(("SumoNetwork", "load_network"), "pgmarl_sumo.sumo.adapter"),
    "RunConfig": "pgmarl_sumo.sumo.config",
    "SumoFleetEnv": "pgmarl_sumo.sumo.env",
    "load_closures": "pgmarl_sumo.sumo.rerouters",
    **dict.fromkeys(("PaperConfig", "PaperReport", "run_paper"), "pgmarl_sumo.runs.paper"),
    **dict.fromkeys(("SumoReport", "run_scenario"), "pgmarl_sumo.runs.sumo_run"),
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'pgmarl_sumo' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])


if TYPE_CHECKING:  # for type checkers and IDEs only
    from pgmarl_sumo.core.closures import Closure, ClosureSchedule  # noqa: F401
    from pgmarl_sumo.core.errors import InputError  # noqa: F401
    from pgmarl_sumo.core.observation import encode  # noqa: F401
    from pgmarl_sumo.core.policy_file import load_policy, save_policy  # noqa: F401
    from pgmarl_sumo.core.potentials import Potentials  # noqa: F401
    from pgmarl_sumo.core.qtable import QConfig, QTable  # noqa: F401
    from pgmarl_sumo.core.registry import STRATEGIES, strategy_names  # noqa: F401
    from pgmarl_sumo.core.rewards import RewardConfig  # noqa: F401
    from pgmarl_sumo.core.topology import ACTIONS, Topology  # noqa: F401
    from pgmarl_sumo.grid.episode import EpisodeRecord, run_episode  # noqa: F401
    from pgmarl_sumo.grid.fleet import FleetEnv, StepOutcome  # noqa: F401
    from pgmarl_sumo.grid.maps import (  # noqa: F401
        PAPER_MAP,
        GridMap,
        Scenario,
        ScenarioError,
        load_scenarios,
        random_map,
        sample_scenario,
    )
    from pgmarl_sumo.grid.moves import resolve  # noqa: F401
    from pgmarl_sumo.grid.planned import HungarianCBS, HungarianPP  # noqa: F401
    from pgmarl_sumo.grid.rewards import reward_terms  # noqa: F401
    from pgmarl_sumo.grid.shield import Shielded  # noqa: F401
    from pgmarl_sumo.grid.strategies import QPolicy, make_strategy  # noqa: F401
    from pgmarl_sumo.grid.strategy import Strategy  # noqa: F401
    from pgmarl_sumo.grid.training import train  # noqa: F401
    from pgmarl_sumo.runs.paper import PaperConfig, PaperReport, run_paper  # noqa: F401
    from pgmarl_sumo.runs.sumo_run import SumoReport, run_scenario  # noqa: F401
    from pgmarl_sumo.sumo.adapter import SumoNetwork, load_network  # noqa: F401
    from pgmarl_sumo.sumo.config import RunConfig  # noqa: F401
    from pgmarl_sumo.sumo.env import SumoFleetEnv  # noqa: F401
    from pgmarl_sumo.sumo.rerouters import load_closures  # noqa: F401
