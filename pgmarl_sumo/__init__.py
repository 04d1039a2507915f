"""pgmarl-sumo: PG-MARL inspection-fleet scheduling on grids and SUMO districts.

The public API; see the README for a tour.
"""

from pgmarl_sumo.closures import Closure, ClosureSchedule, load_closures
from pgmarl_sumo.episode import EpisodeRecord, run_episode
from pgmarl_sumo.errors import InputError
from pgmarl_sumo.experiment import PaperConfig, PaperReport, run_paper
from pgmarl_sumo.fleet import FleetEnv, StepOutcome
from pgmarl_sumo.grid import (
    PAPER_MAP,
    GridMap,
    Scenario,
    ScenarioError,
    load_scenarios,
    random_map,
    sample_scenario,
)
from pgmarl_sumo.moves import resolve
from pgmarl_sumo.observation import encode
from pgmarl_sumo.planned import HungarianCBS, HungarianPP
from pgmarl_sumo.policies import ALL_STRATEGIES, STRATEGY_NAMES, QPolicy, Strategy, make_strategy
from pgmarl_sumo.policy_file import load_policy, save_policy
from pgmarl_sumo.potentials import Potentials
from pgmarl_sumo.qlearning import QConfig, train
from pgmarl_sumo.rewards import RewardConfig, reward_terms
from pgmarl_sumo.shield import Shielded
from pgmarl_sumo.sumo.adapter import SumoNetwork, load_network
from pgmarl_sumo.sumo.run import RunConfig, SumoReport, run_scenario
from pgmarl_sumo.topology import ACTIONS, Topology

__all__ = [
    "ACTIONS", "ALL_STRATEGIES", "PAPER_MAP", "STRATEGY_NAMES", "EpisodeRecord", "FleetEnv", "GridMap",
    "HungarianCBS", "HungarianPP", "Shielded", "Closure", "ClosureSchedule", "load_closures", "SumoNetwork",
    "load_network", "RunConfig", "SumoReport", "run_scenario",
    "InputError", "PaperConfig", "PaperReport", "Potentials", "QConfig", "QPolicy",
    "RewardConfig", "Scenario", "ScenarioError", "StepOutcome", "Strategy", "Topology",
    "encode", "load_policy", "load_scenarios", "make_strategy", "random_map", "resolve",
    "reward_terms", "run_episode", "run_paper", "sample_scenario", "save_policy", "train",
]
