"""Run one strategy on one scenario in the discrete FleetEnv and record it.

:func:`run_episode` runs the episode in the compiled kernel
(:func:`pgmarl_sumo.grid.kernel.evaluate`) where it implements the strategy
(:meth:`~pgmarl_sumo.grid.strategy.Strategy.kernel_args`: ``greedy``,
``hungarian-bfs``, ``pgmarl``, its no-learning control and the ablation
variants without loop breaker or back-off); else, and always in
:func:`run_episode_python` (the readable reference), through
:class:`~pgmarl_sumo.grid.fleet.FleetEnv` and the strategy's ``act``. Both give the
same record for the same generator, apart from ``exec_s``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pgmarl_sumo.core.topology import STAY, Topology
from pgmarl_sumo.grid.strategy import Strategy


@dataclass(frozen=True)
class EpisodeRecord:
    """Metrics and trajectory of one episode.

    ``positions`` and ``targets`` are ``(T + 1, agents)`` (node, and target
    node or -1, at every t = 0…T); ``actions`` is ``(T, agents)``.
    """

    total_steps: int
    static_collisions: int
    agent_collisions: int
    makespan: int
    success: bool
    exec_s: float
    decisions: int
    positions: np.ndarray
    actions: np.ndarray
    targets: np.ndarray

    @property
    def collisions(self) -> int:
        return self.static_collisions + self.agent_collisions

    def metrics(self) -> dict:
        """The eval.csv columns of this episode."""
        return {
            "total_steps": self.total_steps,
            "static_collisions": self.static_collisions,
            "agent_collisions": self.agent_collisions,
            "collisions": self.collisions,
            "makespan": self.makespan,
            "success": self.success,
            "exec_s": self.exec_s,
            "decisions": self.decisions,
        }


def run_episode(
    strategy: Strategy,
    topology: Topology,
    agents: np.ndarray,
    tasks: np.ndarray,
    rng: np.random.Generator,
    max_steps: int = 200,
) -> EpisodeRecord:
    """Execute ``strategy`` until every task is done or ``max_steps`` is reached.

    ``exec_s`` is the wall time of the whole episode (decisions, allocation,
    dynamics; compiled code where the kernel implements the strategy);
    ``decisions`` counts actions chosen for agents with a target. A failed
    episode's makespan is the step cap.
    """
    args = strategy.kernel_args()
    if args is None:
        return run_episode_python(strategy, topology, agents, tasks, rng, max_steps)
    from pgmarl_sumo.grid import kernel

    counts, positions, actions, targets = kernel.evaluate(topology=topology, agents=agents, tasks=tasks,
                                                          rng=rng, max_steps=max_steps, **args)
    finished = counts["makespan"] >= 0
    return EpisodeRecord(
        total_steps=counts["total_steps"],
        static_collisions=counts["static_collisions"],
        agent_collisions=counts["agent_collisions"],
        makespan=counts["makespan"] if finished else counts["t"],
        success=finished,
        exec_s=counts["exec_s"],
        decisions=counts["decisions"],
        positions=positions,
        actions=actions,
        targets=targets,
    )


def run_episode_python(
    strategy: Strategy,
    topology: Topology,
    agents: np.ndarray,
    tasks: np.ndarray,
    rng: np.random.Generator,
    max_steps: int = 200,
) -> EpisodeRecord:
    """:func:`run_episode` through :class:`~pgmarl_sumo.grid.fleet.FleetEnv` and ``strategy.act`` only."""
    env = strategy.make_env(topology, max_steps)
    start = time.perf_counter()
    env.reset(agents, tasks)
    positions, targets, actions = [env.pos.copy()], [env.target_nodes()], []
    decisions = 0
    while not env.finished and not env.truncated:
        acts = strategy.act(env, rng)
        acts = np.where(env.targets >= 0, acts, STAY)
        decisions += int(np.count_nonzero(env.targets >= 0))
        env.step(acts)
        actions.append(acts)
        positions.append(env.pos.copy())
        targets.append(env.target_nodes())
    exec_s = time.perf_counter() - start
    n = len(agents)
    return EpisodeRecord(
        total_steps=env.total_steps,
        static_collisions=env.static_collisions,
        agent_collisions=env.agent_collisions,
        makespan=env.makespan if env.finished else env.t,
        success=env.finished,
        exec_s=exec_s,
        decisions=decisions,
        positions=np.array(positions, dtype=np.int64).reshape(-1, n),
        actions=np.array(actions, dtype=np.int64).reshape(-1, n),
        targets=np.array(targets, dtype=np.int64).reshape(-1, n),
    )
