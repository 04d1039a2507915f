"""The grid world as a PettingZoo ``ParallelEnv``.

Observations are the PG-MARL state index (``Discrete(144)``), actions
``Discrete(5)`` in the order up, down, left, right, stay. Targets follow the
Hungarian allocation over BFS distances, recomputed on task completion.
Rewards are :mod:`pgmarl_sumo.rewards`' terms; ``infos[agent]["reward_terms"]``
holds them by name. Every agent terminates when all tasks are done and is
truncated at the step cap; ``agents`` is then empty.
"""

from __future__ import annotations

import numpy as np
from gymnasium.spaces import Discrete
from pettingzoo import ParallelEnv

from pgmarl_sumo.fleet import FleetEnv
from pgmarl_sumo.grid import PAPER_MAP, GridMap, Scenario, check_scenario, sample_scenario
from pgmarl_sumo.observation import N_STATES, Sensing, StateKind, encode
from pgmarl_sumo.rewards import RewardConfig, reward_terms, total_reward
from pgmarl_sumo.topology import N_ACTIONS


class GridFleetParallelEnv(ParallelEnv):
    """PG-MARL's grid world for PettingZoo users.

    Args:
        map: the ASCII map; n_agents, n_tasks: fleet and task count.
        max_steps: step cap; rewards: reward weights and shaping form.
        state_kind, sensing: the observation variant.

    ``reset(options={"scenario": Scenario})`` plays a given scenario instead
    of sampling one.
    """

    metadata = {"name": "pgmarl_grid_v0", "render_modes": []}

    def __init__(
        self,
        map: tuple[str, ...] = PAPER_MAP,
        n_agents: int = 3,
        n_tasks: int = 6,
        max_steps: int = 200,
        rewards: RewardConfig | None = None,
        state_kind: StateKind = "target-sign",
        sensing: Sensing = "static",
    ) -> None:
        self.grid = GridMap(map)
        self.n_tasks = n_tasks
        self.rewards = rewards or RewardConfig()
        self.state_kind, self.sensing = state_kind, sensing
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.agents: list[str] = []
        self._obs_spaces = {a: Discrete(N_STATES) for a in self.possible_agents}
        self._act_spaces = {a: Discrete(N_ACTIONS) for a in self.possible_agents}
        self.fleet = FleetEnv(self.grid.topology, max_steps=max_steps)
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> Discrete:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> Discrete:
        return self._act_spaces[agent]

    def _observe(self) -> dict[str, int]:
        f = self.fleet
        s = encode(f.topology, f.pos, f.target_nodes(), f.target_fields(), self.state_kind, self.sensing)
        return {a: int(s[i]) for i, a in enumerate(self.possible_agents) if a in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        scenario = (options or {}).get("scenario")
        if scenario is None:
            scenario = sample_scenario(self.grid, len(self.possible_agents), self.n_tasks, self._rng)
        elif not isinstance(scenario, Scenario) or len(scenario.agents) != len(self.possible_agents):
            raise ValueError("options['scenario'] must be a Scenario with one cell per agent")
        else:
            check_scenario(scenario, self.grid)
        self.fleet.reset(self.grid.nodes(scenario.agents), self.grid.nodes(scenario.tasks))
        self.agents = list(self.possible_agents)
        return self._observe(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]):
        acts = np.array([actions.get(a, 4) for a in self.possible_agents], dtype=np.int64)
        out = self.fleet.step(acts)
        terms = reward_terms(self.rewards, out)
        reward = total_reward(terms)
        done, cut = self.fleet.finished, self.fleet.truncated
        obs = self._observe()
        live = [(i, a) for i, a in enumerate(self.possible_agents) if a in self.agents]
        rewards = {a: float(reward[i]) for i, a in live}
        terminations = {a: done for _, a in live}
        truncations = {a: cut for _, a in live}
        infos = {a: {"reward_terms": {k: float(v[i]) for k, v in terms.items()},
                     "collided": bool(out.collided[i])} for i, a in live}
        if done or cut:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
