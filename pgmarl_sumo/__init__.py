"""pgmarl-sumo: PG-MARL inspection-fleet scheduling on grids and SUMO districts.

The public API; see the README for a tour. Names are imported on first use,
so ``import pgmarl_sumo`` loads neither SUMO nor pandas nor matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: public name → module that defines it
_EXPORTS: dict[str, str] = {
    **dict.fromkeys(("Closure", "ClosureSchedule"), "pgmarl_sumo.closures"),
    "load_closures": "pgmarl_sumo.sumo.closures",
    **dict.fromkeys(("EpisodeRecord", "run_episode"), "pgmarl_sumo.episode"),
    "InputError": "pgmarl_sumo.errors",
    **dict.fromkeys(("PaperConfig", "PaperReport", "run_paper"), "pgmarl_sumo.experiment"),
    **dict.fromkeys(("FleetEnv", "StepOutcome"), "pgmarl_sumo.fleet"),
    **dict.fromkeys(("PAPER_MAP", "GridMap", "Scenario", "ScenarioError", "load_scenarios", "random_map",
                     "sample_scenario"), "pgmarl_sumo.grid"),
    "resolve": "pgmarl_sumo.moves",
    "encode": "pgmarl_sumo.observation",
    **dict.fromkeys(("HungarianCBS", "HungarianPP"), "pgmarl_sumo.planned"),
    **dict.fromkeys(("QPolicy", "make_strategy"), "pgmarl_sumo.policies"),
    "Strategy": "pgmarl_sumo.strategy",
    **dict.fromkeys(("STRATEGIES", "strategy_names"), "pgmarl_sumo.registry"),
    **dict.fromkeys(("load_policy", "save_policy"), "pgmarl_sumo.policy_file"),
    "Potentials": "pgmarl_sumo.potentials",
    **dict.fromkeys(("QConfig", "train"), "pgmarl_sumo.qlearning"),
    **dict.fromkeys(("RewardConfig", "reward_terms"), "pgmarl_sumo.rewards"),
    "Shielded": "pgmarl_sumo.shield",
    **dict.fromkeys(("SumoNetwork", "load_network"), "pgmarl_sumo.sumo.adapter"),
    "SumoFleetEnv": "pgmarl_sumo.sumo.env",
    "RunConfig": "pgmarl_sumo.sumo.plan",
    **dict.fromkeys(("SumoReport", "run_scenario"), "pgmarl_sumo.sumo.run"),
    **dict.fromkeys(("ACTIONS", "Topology"), "pgmarl_sumo.topology"),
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
    from pgmarl_sumo.closures import Closure, ClosureSchedule  # noqa: F401
    from pgmarl_sumo.episode import EpisodeRecord, run_episode  # noqa: F401
    from pgmarl_sumo.errors import InputError  # noqa: F401
    from pgmarl_sumo.experiment import PaperConfig, PaperReport, run_paper  # noqa: F401
    from pgmarl_sumo.fleet import FleetEnv, StepOutcome  # noqa: F401
    from pgmarl_sumo.grid import (  # noqa: F401
        PAPER_MAP,
        GridMap,
        Scenario,
        ScenarioError,
        load_scenarios,
        random_map,
        sample_scenario,
    )
    from pgmarl_sumo.moves import resolve  # noqa: F401
    from pgmarl_sumo.observation import encode  # noqa: F401
    from pgmarl_sumo.planned import HungarianCBS, HungarianPP  # noqa: F401
    from pgmarl_sumo.policies import QPolicy, make_strategy  # noqa: F401
    from pgmarl_sumo.policy_file import load_policy, save_policy  # noqa: F401
    from pgmarl_sumo.potentials import Potentials  # noqa: F401
    from pgmarl_sumo.qlearning import QConfig, train  # noqa: F401
    from pgmarl_sumo.registry import STRATEGIES, strategy_names  # noqa: F401
    from pgmarl_sumo.rewards import RewardConfig, reward_terms  # noqa: F401
    from pgmarl_sumo.shield import Shielded  # noqa: F401
    from pgmarl_sumo.strategy import Strategy  # noqa: F401
    from pgmarl_sumo.sumo.adapter import SumoNetwork, load_network  # noqa: F401
    from pgmarl_sumo.sumo.closures import load_closures  # noqa: F401
    from pgmarl_sumo.sumo.env import SumoFleetEnv  # noqa: F401
    from pgmarl_sumo.sumo.plan import RunConfig  # noqa: F401
    from pgmarl_sumo.sumo.run import SumoReport, run_scenario  # noqa: F401
    from pgmarl_sumo.topology import ACTIONS, Topology  # noqa: F401
