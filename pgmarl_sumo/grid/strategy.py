"""The grid strategy interface: the environment in, one action per agent out.

A strategy names the allocation it needs (``allocator``, ``metric``,
``reassign``, used to build its :class:`~pgmarl_sumo.grid.fleet.FleetEnv`) and maps
the environment to one action per agent in :meth:`Strategy.act`; where the
compiled kernel repeats both, :meth:`Strategy.kernel_args` says how to call it.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pgmarl_sumo.grid.fleet import FleetEnv


class Strategy:
    """Base: allocation settings plus :meth:`act`."""

    name: ClassVar[str]
    allocator: ClassVar[str] = "hungarian"
    metric: ClassVar[str] = "bfs"
    reassign: ClassVar[str] = "on-completion"

    def make_env(self, topology, max_steps: int) -> FleetEnv:
        """A FleetEnv with this strategy's allocation."""
        return FleetEnv(topology, allocator=self.allocator, metric=self.metric,
                        reassign=self.reassign, max_steps=max_steps)

    def act(self, env: FleetEnv, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError

    def kernel_args(self) -> dict | None:
        """The arguments of :func:`pgmarl_sumo.grid.kernel.evaluate` (its ``kind`` and the rest) that
        run this strategy's episodes exactly, allocation and act, or None: Python only. A
        subclass that changes either must override this."""
        return None
