"""The controller that drives each of our SUMO strategies, by name: the one table the episodes read.

``sumo-taxi`` is not here: SUMO dispatches it itself (:mod:`pgmarl_sumo.sumo.taxi`).
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.core.qtable import QConfig, QTable
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.controllers import (
    Commit,
    Controller,
    GreedyController,
    LearnedYieldController,
    NextHopController,
    QController,
    ReplanController,
    RouteController,
)
from pgmarl_sumo.sumo.informed import VrpCentroidsController, VrpOracleController
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.sampled import VrpSampledController
from pgmarl_sumo.sumo.value import VALUE_CONTROLLERS
from pgmarl_sumo.sumo.vrp import VrpController

CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (RouteController, ReplanController, VrpController, VrpOracleController,
                        VrpCentroidsController, VrpSampledController, GreedyController, QController,
                        LearnedYieldController, NextHopController, *VALUE_CONTROLLERS)}


def uses_history(name: str) -> bool:
    """Whether strategy ``name``'s jobs carry the training episodes' requests (``Job.history``)."""
    return CONTROLLERS.get(name, Controller).uses_history


def uses_process(name: str) -> bool:
    """Whether strategy ``name``'s jobs carry the run's arrival process (``Job.arrivals``,
    ``Job.hotspots``)."""
    return CONTROLLERS.get(name, Controller).uses_process


def training_seed(name: str) -> int | None:
    """The training seed of strategy ``name``'s history (None: the run's seed)."""
    return getattr(CONTROLLERS.get(name, Controller), "training_seed", None)


def make_controller(name: str, network: SumoNetwork, router: TurnRouter, policy: QTable | None,
                    rng: np.random.Generator, commit: Commit = "late") -> Controller:
    """The controller of strategy ``name``; ``KeyError`` lists the valid names.

    ``nexthop`` runs the pgmarl executor: it needs ``policy`` only for the
    observation settings, and without one uses next-hop-sign with teammates.
    """
    if issubclass(CONTROLLERS.get(name, Controller), QController):
        if policy is None and name != NextHopController.name:
            raise ValueError(f"the {name} strategy needs a policy")
        policy = policy or QTable.zeros(1, QConfig(state_kind="next-hop-sign", sensing="static+teammates"))
        return CONTROLLERS[name](network, router, policy, rng, commit)
    try:
        return CONTROLLERS[name](network, router, commit)
    except KeyError:
        raise KeyError(f"unknown SUMO strategy {name!r}; valid: {', '.join(CONTROLLERS)}") from None
