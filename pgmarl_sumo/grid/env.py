"""The grid world as a PettingZoo environment: ``parallel_env()`` and, through PettingZoo's
conversion wrapper, the AEC ``env()``.

Observations are the PG-MARL state index (``Discrete(144)``, a 0-d ``int64`` array) or,
with ``obs="local-grid"``, an egocentric ``float32`` window of radius R (planes: obstacles,
teammates, tasks, target direction); actions ``Discrete(5)`` (up, down, left, right, stay);
targets follow the Hungarian allocation, recomputed on task completion. ``infos[agent]``
holds the ``reward_terms`` by name and an ``action_mask`` (a masked move is legal and counts
a static collision). ``state()`` is the global ``int8`` view (barriers, remaining
tasks, one plane per agent); render modes ``ansi`` and ``rgb_array``. A bad action
raises ``ValueError`` naming the agent. ``docs/grid.md`` documents the env.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from gymnasium.spaces import Box, Discrete
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import parallel_to_aec

from pgmarl_sumo.core.observation import N_STATES, Sensing, StateKind, encode
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import ACTIONS, N_ACTIONS
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, Scenario, check_scenario, sample_scenario
from pgmarl_sumo.grid.rewards import reward_terms, total_reward

RENDER_MODES = ("ansi", "rgb_array")
ObsKind = Literal["state-index", "local-grid"]
OBS_KINDS: tuple[str, ...] = ("state-index", "local-grid")
#: the planes of a ``local-grid`` observation, in order
LOCAL_PLANES = ("obstacles", "teammates", "tasks", "target")
#: rgb_array colours: free, barrier, remaining task, agents (cycled)
_FREE, _BARRIER, _TASK = (235, 235, 235), (40, 40, 40), (230, 160, 20)
_AGENT_COLOURS = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (140, 86, 75))


class GridFleetParallelEnv(ParallelEnv):
    """PG-MARL's grid world for PettingZoo users.

    Args:
        map: the ASCII map; n_agents, n_tasks: fleet and task count.
        max_steps: step cap; rewards: reward weights and shaping form.
        state_kind, sensing: the variant of the PG-MARL state index.
        obs: ``"state-index"`` (the paper's ``Discrete(144)``) or ``"local-grid"``: per agent a
            ``(4, 2R+1, 2R+1)`` window centred on it, planes :data:`LOCAL_PLANES` — barriers and
            the outside of the map, the other agents, the remaining tasks, and its target's cell,
            clipped to the window's border when farther than R (none without a target).
        radius: R of ``local-grid``.
        render_mode: None, ``"ansi"`` or ``"rgb_array"``.
        cell_px: pixels per cell of ``rgb_array`` frames.

    ``reset(options={"scenario": Scenario})`` plays a given scenario instead
    of sampling one.
    """

    metadata = {"name": "pgmarl_grid_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True}

    def __init__(
        self,
        map: tuple[str, ...] = PAPER_MAP,
        n_agents: int = 3,
        n_tasks: int = 6,
        max_steps: int = 200,
        rewards: RewardConfig | None = None,
        state_kind: StateKind = "target-sign",
        sensing: Sensing = "static",
        obs: ObsKind = "state-index",
        radius: int = 3,
        render_mode: str | None = None,
        cell_px: int = 16,
    ) -> None:
        if obs not in OBS_KINDS:
            raise ValueError(f"obs must be one of {', '.join(OBS_KINDS)}, not {obs!r}")
        if isinstance(radius, bool) or not isinstance(radius, int) or radius < 1:
            raise ValueError(f"radius must be an integer ≥ 1, not {radius!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}, "
                             f"not {render_mode!r}")
        self.grid = GridMap(map)
        self.n_tasks = n_tasks
        self.rewards = rewards or RewardConfig()
        self.state_kind, self.sensing = state_kind, sensing
        self.render_mode = render_mode
        self.cell_px = cell_px
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.agents: list[str] = []
        self.obs_kind, self.radius = obs, radius
        side = 2 * radius + 1
        self._obs_spaces = {a: Discrete(N_STATES) if obs == "state-index" else
                            Box(0.0, 1.0, shape=(len(LOCAL_PLANES), side, side), dtype=np.float32)
                            for a in self.possible_agents}
        self._act_spaces = {a: Discrete(N_ACTIONS) for a in self.possible_agents}
        h, w = self.grid.shape
        self._walls = np.pad(self._barriers(), radius, constant_values=1)
        """The barriers with the outside of the map as a border R cells wide."""
        self.state_space = Box(0, 1, shape=(2 + n_agents, h, w), dtype=np.int8)
        self.fleet = FleetEnv(self.grid.topology, max_steps=max_steps)
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> Discrete:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> Discrete:
        return self._act_spaces[agent]

    def _barriers(self) -> np.ndarray:
        return np.array([[ch == "#" for ch in row] for row in self.grid.rows], dtype=np.int8)

    def _observe(self) -> dict[str, np.ndarray]:
        if self.obs_kind == "local-grid":
            return self._local_grids()
        f = self.fleet
        s = encode(f.topology, f.pos, f.target_nodes(), f.target_fields(), self.state_kind, self.sensing)
        return {a: np.array(s[i], dtype=np.int64) for i, a in enumerate(self.possible_agents)
                if a in self.agents}

    def _local_grids(self) -> dict[str, np.ndarray]:
        """Each live agent's egocentric window (see :class:`GridFleetParallelEnv`)."""
        f, r = self.fleet, self.radius
        cells = self.grid.cell_of_node
        h, w = self.grid.shape
        fleet, tasks = np.zeros((2, h + 2 * r, w + 2 * r), dtype=np.int8)
        at = cells[f.pos] + r
        np.add.at(fleet, (at[:, 0], at[:, 1]), 1)
        left = cells[f.tasks[f.remaining]] + r
        tasks[left[:, 0], left[:, 1]] = 1
        targets = f.target_nodes()
        out = {}
        for i, a in enumerate(self.possible_agents):
            if a not in self.agents:
                continue
            (y, x), window = at[i], np.s_[at[i][0] - r:at[i][0] + r + 1, at[i][1] - r:at[i][1] + r + 1]
            o = np.zeros(self._obs_spaces[a].shape, dtype=np.float32)
            o[0], o[1], o[2] = self._walls[window], fleet[window], tasks[window]
            o[1, r, r] -= 1  # itself
            if targets[i] >= 0:
                dy, dx = np.clip(cells[targets[i]] + r - (y, x), -r, r)
                o[3, r + dy, r + dx] = 1
            out[a] = o
        return out

    def _masks(self) -> np.ndarray:
        return (self.fleet.topology.move_table()[self.fleet.pos] >= 0).astype(np.int8)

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
        masks = self._masks()
        return self._observe(), {a: {"action_mask": masks[i]} for i, a in enumerate(self.agents)}

    def _actions(self, actions: dict) -> np.ndarray:
        """Validated joint action, one 0..4 per agent (every agent is live when this is called)."""
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions: {sorted(map(str, unknown))[0]} is not a live agent "
                             f"(live: {', '.join(self.agents)})")
        out = np.empty(len(self.possible_agents), dtype=np.int64)
        for i, agent in enumerate(self.possible_agents):
            if agent not in actions:
                raise ValueError(f"actions: no action for {agent}")
            a = actions[agent]
            if isinstance(a, np.ndarray) and a.ndim == 0:
                a = a[()]
            if isinstance(a, bool | np.bool_) or not isinstance(a, int | np.integer) \
                    or not 0 <= a < N_ACTIONS:
                raise ValueError(f"actions[{agent!r}]: {a!r} is not an action; use an integer 0-4 "
                                 f"({', '.join(ACTIONS)})")
            out[i] = a
        return out

    def step(self, actions: dict):
        if not self.agents:  # the episode is over: nothing moves until reset
            return {}, {}, {}, {}, {}
        out = self.fleet.step(self._actions(actions))
        terms = reward_terms(self.rewards, out)
        reward = total_reward(terms)
        done, cut = self.fleet.finished, self.fleet.truncated
        obs = self._observe()
        masks = self._masks()
        live = list(enumerate(self.possible_agents))
        rewards = {a: float(reward[i]) for i, a in live}
        terminations = {a: done for _, a in live}
        truncations = {a: cut for _, a in live}
        infos = {a: {"reward_terms": {k: float(v[i]) for k, v in terms.items()},
                     "collided": bool(out.collided[i]), "action_mask": masks[i]} for i, a in live}
        if done or cut:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state planes (see the module docstring)."""
        planes = np.zeros(self.state_space.shape, dtype=np.int8)
        cells = self.grid.cell_of_node
        planes[0] = self._barriers()
        if hasattr(self.fleet, "pos"):
            task_cells = cells[self.fleet.tasks[self.fleet.remaining]]
            planes[1, task_cells[:, 0], task_cells[:, 1]] = 1
            agent_cells = cells[self.fleet.pos]
            planes[2 + np.arange(len(agent_cells)), agent_cells[:, 0], agent_cells[:, 1]] = 1
        return planes

    def render(self) -> str | np.ndarray | None:
        """The current frame in ``render_mode`` (None without one)."""
        if self.render_mode is None:
            return None
        planes = self.state()
        if self.render_mode == "ansi":
            chars = np.where(planes[0] == 1, "#", np.where(planes[1] == 1, "*", "."))
            for i, plane in enumerate(planes[2:]):
                chars[plane == 1] = str(i % 10)
            return "\n".join("".join(row) for row in chars)
        img = np.empty(planes.shape[1:] + (3,), dtype=np.uint8)
        img[:] = _FREE
        img[planes[0] == 1] = _BARRIER
        img[planes[1] == 1] = _TASK
        for i, plane in enumerate(planes[2:]):
            img[plane == 1] = _AGENT_COLOURS[i % len(_AGENT_COLOURS)]
        return img.repeat(self.cell_px, axis=0).repeat(self.cell_px, axis=1)

    def close(self) -> None:
        """Nothing to release (rendering draws into arrays)."""


def parallel_env(**kwargs) -> GridFleetParallelEnv:
    """The grid world as a PettingZoo ``ParallelEnv`` (arguments of :class:`GridFleetParallelEnv`)."""
    return GridFleetParallelEnv(**kwargs)


def env(**kwargs) -> AECEnv:
    """The grid world as a PettingZoo AEC env (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(**kwargs))
