"""Every strategy name the project knows: which worlds it runs in, and what it is.

The one list the command line, the grid runners and the SUMO runner read;
the factories live with the implementations (:func:`pgmarl_sumo.grid.strategies.make_strategy`
for the grid, :func:`pgmarl_sumo.sumo.strategies.make_controller` and
:mod:`pgmarl_sumo.sumo.worker` for SUMO). On the grid, any strategy also runs
behind the safety shield as ``<name>+shield``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

World = Literal["grid", "sumo"]


@dataclass(frozen=True)
class StrategyInfo:
    name: str
    worlds: tuple[World, ...]
    summary: str
    learned: bool = False
    """Needs a trained policy."""
    default: bool = True
    """Run when no strategies are named."""
    completion_only: bool = False
    """Plans with weights only the ``completion`` objective sums."""


STRATEGIES: dict[str, StrategyInfo] = {s.name: s for s in (
    StrategyInfo("pgmarl", ("grid", "sumo"), "the learned Q-tables on the PG-MARL observation", learned=True),
    StrategyInfo("pgmarl-learned-yield", ("sumo",), "the pgmarl executor without the hand-written "
                 "yielding rule: the table decides when to give way (train it with train --in-sumo)",
                 learned=True, default=False),
    StrategyInfo("nexthop", ("sumo",), "the pgmarl executor with the Q choice replaced by the shortest-path "
                 "next hop (the no-learning control)"),
    StrategyInfo("hungarian-bfs", ("grid", "sumo"), "Hungarian assignment + shortest routes (the paper's "
                 "Auction+BFS); in SUMO blind to later closures"),
    StrategyInfo("hungarian-bfs-replan", ("sumo",), "hungarian-bfs re-planning routes a closure cuts"),
    StrategyInfo("vrp", ("sumo",), "rolling-horizon vehicle routing: each vehicle's sequence of open tasks "
                 "(--objective makespan|completion), its legs driven as hungarian-bfs-replan's"),
    StrategyInfo("vrp-oracle", ("sumo",), "vrp told every request of the episode from the start (it may "
                 "drive for one before its release, serve it only from then): the perfect-information bound",
                 default=False),
    StrategyInfo("vrp-centroids", ("sumo",), "vrp; a vehicle without a task waits at a k-means centre of the "
                 "training episodes' requests (a hand rule that uses history)", default=False),
    StrategyInfo("vrp-sampled", ("sumo",), "vrp planning, besides the known tasks, requests it samples from "
                 "the true arrival process (rate and hot spots) to place its vehicles; serves only real ones",
                 default=False),
    *(StrategyInfo(f"vrp-value-s{seed}", ("sumo",), "vrp; a vehicle without a task waits at a peak of a "
                   "value V(junction, time bin) learned by TD(0) from the training episodes of training seed "
                   f"{seed}", default=False) for seed in (0, 1, 2)),
    *(StrategyInfo(f"vrp-value-weighted-s{seed}", ("sumo",), f"vrp-value-s{seed} whose plan also pays "
                   "--value-weight seconds per unit of V it gives up where it leaves a vehicle (the learned "
                   "row; --objective completion)", default=False, completion_only=True)
      for seed in (0, 1, 2)),
    *(StrategyInfo(f"vrp-potential-s{seed}", ("sumo",), f"vrp-value-weighted-s{seed} with V as the "
                   "potential of the PG-MARL executor's idle moves: a vehicle without a task climbs V "
                   "junction by junction (--objective completion)", default=False, completion_only=True)
      for seed in (0, 1, 2)),
    StrategyInfo("hungarian-pp", ("grid",), "Hungarian assignment + prioritized space-time planning"),
    StrategyInfo("hungarian-cbs", ("grid",), "Hungarian assignment + conflict-based search per leg "
                 "(collision-free, optimal or bounded)"),
    StrategyInfo("vrp-cbs", ("grid",), "a minimum-makespan sequence plan of every task, each leg by "
                 "conflict-based search (hungarian-cbs's legs)"),
    StrategyInfo("greedy", ("grid", "sumo"), "each vehicle heads for its Manhattan-nearest task"),
    StrategyInfo("sumo-taxi", ("sumo",), "SUMO's own device.taxi dispatch (tasks as ride requests)"),
)}
SHIELD_SUFFIX = "+shield"
#: a learned row's no-learning control: the same executor, the table replaced by "move where the
#: direction signs point" (:func:`pgmarl_sumo.core.observation.sign_actions`)
NO_LEARNING_SUFFIX = ":no-learning"


#: the paper's three strategies (the ``paper`` command's default)
PAPER_STRATEGIES: tuple[str, ...] = ("greedy", "hungarian-bfs", "pgmarl")


def grid_strategy_names() -> tuple[str, ...]:
    """Every name the grid's strategy factory knows: the grid's strategies, then each behind the shield."""
    names = strategy_names("grid")
    return names + tuple(f"{n}{SHIELD_SUFFIX}" for n in names)


def strategy_names(world: World) -> tuple[str, ...]:
    """Names of the strategies that run in ``world``, in registry order."""
    return tuple(s.name for s in STRATEGIES.values() if world in s.worlds)


def default_names(world: World) -> tuple[str, ...]:
    """The strategies of ``world`` run when none are named."""
    return tuple(s.name for s in STRATEGIES.values() if world in s.worlds and s.default)


def describe(world: World) -> str:
    """One line per strategy of ``world`` (for ``--help``)."""
    return "; ".join(f"{s.name}: {s.summary}" for s in STRATEGIES.values() if world in s.worlds)
