"""FleetEnv: the discrete multi-agent world on any :class:`Topology`.

One step follows a fixed skeleton: read the targets → apply the agents'
actions through :func:`pgmarl_sumo.grid.moves.resolve` → mark tasks visited →
measure distances to the old targets → reassign targets (the allocation
layer, only when a task was completed) → report. Counting (``docs/paper.md``):
``total_steps`` counts node moves of the whole fleet, ``makespan`` time steps
until every task is done, ``collisions`` blocked moves (static plus agent).

A task is done when any agent stands on its node after a step. Targets come
from an allocator over BFS distances to the remaining tasks (or, with the
``vrp`` allocator, the first task of each agent's sequence in a plan of all of
them, :func:`pgmarl_sumo.allocation.vrp.solve` for the makespan); an agent left
without a task waits (target -1) instead of chasing another's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from pgmarl_sumo.allocation.assignment import ALLOCATORS
from pgmarl_sumo.core.potentials import Potentials
from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.grid.moves import resolve

Reassign = Literal["on-completion", "every-step"]
Metric = Literal["bfs", "manhattan"]
#: the allocator that plans every agent's sequence of tasks (its first one is the target)
SEQUENCES = "vrp"


@dataclass(frozen=True)
class StepOutcome:
    """Per-agent facts of one step (arrays of shape ``(agents,)``)."""

    actions: np.ndarray
    moved: np.ndarray
    static_blocked: np.ndarray
    agent_blocked: np.ndarray
    #: the agent had a target when it acted
    active: np.ndarray
    #: the target the agent acted on (task index, -1 none)
    target: np.ndarray
    #: number of tasks the agent completed in this step (0 or 1)
    completed: np.ndarray
    #: the agent reached its own target
    reached_target: np.ndarray
    #: hop distance to the acted-on target before and after the step (0 once reached)
    dist_before: np.ndarray
    dist_after: np.ndarray

    @property
    def collided(self) -> np.ndarray:
        return self.static_blocked | self.agent_blocked


class FleetEnv:
    """Agents visiting task nodes on a topology, with synchronous moves.

    Args:
        topology: the network (its closure mask is respected at every step).
        allocator: name in :data:`allocation.ALLOCATORS`, or :data:`SEQUENCES`.
        metric: the allocator's cost: ``bfs`` hop distance (closure-aware) or
            ``manhattan`` distance of the coordinates (the naive baseline's).
        reassign: ``on-completion`` (recompute targets when a task is done,
            avoiding target thrashing) or ``every-step``.
        max_steps: the step cap; an episode reaching it with tasks left failed.
    """

    def __init__(
        self,
        topology: Topology,
        *,
        allocator: str = "hungarian",
        metric: Metric = "bfs",
        reassign: Reassign = "on-completion",
        max_steps: int = 200,
    ) -> None:
        if allocator not in ALLOCATORS and allocator != SEQUENCES:
            raise KeyError(f"unknown allocator {allocator!r}; valid: {', '.join([*ALLOCATORS, SEQUENCES])}")
        self.topology = topology
        self.allocator = allocator
        self.metric = metric
        self.reassign = reassign
        self.max_steps = max_steps

    def reset(self, agents: np.ndarray, tasks: np.ndarray) -> None:
        """Start an episode with agents and tasks at the given (distinct) nodes."""
        self.pos = np.asarray(agents, dtype=np.int64).copy()
        self.tasks = np.asarray(tasks, dtype=np.int64).copy()
        if self.tasks.size == 0:
            raise ValueError("an episode needs at least one task")
        self.remaining = np.ones(self.tasks.size, dtype=bool)
        self.done_at = np.full(self.tasks.size, -1, dtype=np.int64)
        self.done_by = np.full(self.tasks.size, -1, dtype=np.int64)
        self.potentials = Potentials(self.topology, self.tasks)
        self.t = 0
        self.total_steps = 0
        self.static_collisions = 0
        self.agent_collisions = 0
        self.makespan = -1
        self.targets = np.full(self.pos.size, -1, dtype=np.int64)
        self._task_at = np.full(self.topology.n_nodes, -1, dtype=np.int64)
        self._task_at[self.tasks] = np.arange(self.tasks.size)
        self.assign_targets()

    # --- allocation -----------------------------------------------------------------
    def assign_targets(self) -> None:
        """Recompute every agent's target over the remaining tasks."""
        left = np.flatnonzero(self.remaining)
        if self.metric == "bfs":
            cost = self.potentials.field[left][:, self.pos].T
        else:
            xy = self.topology.xy
            cost = np.abs(xy[self.pos][:, None, :] - xy[self.tasks[left]][None, :, :]).sum(axis=2)
        pick = self._first_of_sequences(cost, left) if self.allocator == SEQUENCES else \
            ALLOCATORS[self.allocator](cost)
        self.targets = left[pick] if left.size else pick
        self.targets[pick < 0] = -1

    def _first_of_sequences(self, cost: np.ndarray, left: np.ndarray) -> np.ndarray:
        """The first task (an index into ``left``) of each agent's sequence in a minimum-makespan plan
        of every remaining task (a visit takes no time; seed 0), -1 for an agent the plan leaves idle."""
        from pgmarl_sumo.allocation.vrp import VrpInstance, solve

        between = self.potentials.field[left][:, self.tasks[left]].T
        reachable = np.isfinite(cost).any(axis=0)
        keep = np.flatnonzero(reachable)
        inst = VrpInstance(cost[:, keep], between[np.ix_(keep, keep)], np.zeros(keep.size),
                           np.zeros(self.pos.size))
        routes, _ = solve(inst, "makespan")
        return np.array([keep[r[0]] if r else -1 for r in routes], dtype=np.int64)

    def target_fields(self) -> np.ndarray:
        """``(agents, nodes)`` distance field of each agent's target (``inf`` rows if none)."""
        field = self.potentials.field
        rows = field[np.maximum(self.targets, 0)]
        rows[self.targets < 0] = np.inf
        return rows

    def target_nodes(self) -> np.ndarray:
        """Node of each agent's target, -1 where it has none."""
        return np.where(self.targets >= 0, self.tasks[np.maximum(self.targets, 0)], -1)

    # --- dynamics -------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return not np.count_nonzero(self.remaining)

    @property
    def truncated(self) -> bool:
        return self.t >= self.max_steps and not self.finished

    def step(self, actions: np.ndarray) -> StepOutcome:
        """Apply one joint action (0..4 per agent) and return what happened."""
        actions = np.asarray(actions, dtype=np.int64)
        target = self.targets.copy()
        active = target >= 0
        field = self.potentials.field
        tgt_rows = np.maximum(target, 0)
        before = np.where(active, field[tgt_rows, self.pos], 0.0)

        intended = self.topology.move_table()[self.pos, actions]
        res = resolve(self.pos, intended, self.topology.n_nodes)
        self.pos = res.new_pos
        self.t += 1
        self.total_steps += int(np.count_nonzero(res.moved))
        self.static_collisions += int(np.count_nonzero(res.static_blocked))
        self.agent_collisions += int(np.count_nonzero(res.agent_blocked))

        hit = self._task_at[self.pos]
        completed = (hit >= 0) & self.remaining[np.maximum(hit, 0)]
        done_tasks = hit[completed]
        self.remaining[done_tasks] = False
        self.done_at[done_tasks] = self.t
        self.done_by[done_tasks] = np.flatnonzero(completed)
        reached = active & completed & (hit == target)
        after = np.where(active & ~reached, field[tgt_rows, self.pos], 0.0)
        if self.finished and self.makespan < 0:
            self.makespan = self.t
        if np.count_nonzero(completed) or self.reassign == "every-step":
            self.assign_targets()
        return StepOutcome(
            actions=actions,
            moved=res.moved,
            static_blocked=res.static_blocked,
            agent_blocked=res.agent_blocked,
            active=active,
            target=target,
            completed=completed.astype(np.int64),
            reached_target=reached,
            dist_before=before,
            dist_after=after,
        )
