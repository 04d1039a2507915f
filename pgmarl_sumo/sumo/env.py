"""The fleet in SUMO as a PettingZoo ``ParallelEnv``: one agent per fleet vehicle, learning in SUMO itself.

An agent acts when its vehicle must choose the edge after a junction (the choice the
``pgmarl`` executor makes with its Q-table); :meth:`SumoFleetEnv.step` applies the
deciding agents' actions and advances SUMO until some agent must decide again.
Everything else is the platform's, as in ``run`` (episode loop, dispatch,
commitment, closures, the fall-back to the broadcast hop). Observations are
``MultiDiscrete`` (the PG-MARL state, the next-hop signs, and per direction closed,
teammate and congested bits), actions ``Discrete(5)`` with an ``action_mask`` in
``infos``, rewards returned by term, ``duration_s`` the simulated time since the agent's
last action; ``state()`` is a fixed-shape global view (vehicles, task slots, known
closures). Render modes ``ansi``, ``rgb_array`` (a map frame) and ``human`` (sumo-gui).
libsumo holds one simulation per process: one env per process, or ``own_process=True``
(traci). ``docs/envs.md`` documents the spaces, rewards, state and episodes.
"""

from __future__ import annotations

import copy
import math
import os
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import replace
from enum import IntEnum
from functools import cache
from pathlib import Path

import numpy as np
from gymnasium.spaces import Box, Discrete, MultiDiscrete
from pettingzoo import ParallelEnv

from pgmarl_sumo.core.observation import N_STATES
from pgmarl_sumo.core.qtable import QTable
from pgmarl_sumo.core.topology import ACTIONS, N_ACTIONS, STAY
from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, plan_episodes, prepare
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.controllers import LearnedYieldController, QController
from pgmarl_sumo.sumo.fleet_def import check_depots
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.recorder import Recorder
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.sim import Simulator
from pgmarl_sumo.sumo.state import FleetState, TaskStatus

_DONE = int(TaskStatus.DONE)
#: observation layout: state index, next-hop signs + 1, closed, teammate, congested bits (×4 each)
OBS_NVEC = np.array([N_STATES, 3, 3, *[2] * 12], dtype=np.int64)
REWARD_TERMS = ("travel", "task", "conflict", "shaping")
RENDER_MODES = ("ansi", "rgb_array", "human")
#: ``state()``: one row of these per fleet vehicle, then one row of :data:`TASK_COLUMNS` per task slot
VEHICLE_COLUMNS = ("arc", "junction", "fraction", "target", "status")
TASK_COLUMNS = ("valid", "arc", "fraction", "vehicle")


class VehicleStatus(IntEnum):
    """A fleet vehicle's ``status`` in ``state()``."""

    PENDING = 0
    """Not in the simulation yet (its depot is held)."""
    DRIVING = 1
    """On its way to its target."""
    IDLE = 2
    """Without a target: parked, or on its way to park."""
    SERVING = 3
    """On its task's edge with its service stop set (approaching the stop or inspecting)."""
    LOST = 4
    """Left the simulation."""


class _EnvController:
    """Mixin for a pgmarl executor whose choice at a junction is an agent's action.

    Edge decisions are deferred (:attr:`pending`) until the episode pauses;
    :meth:`request` then finds the vehicles whose decision includes a choice
    and what each sees there; :meth:`decide_now` makes the decision with the
    action in :attr:`actions`.
    """

    def reset_requests(self) -> None:
        self.pending: dict[int, None] = {}
        self.requests: dict[int, tuple] = {}
        self.actions: dict[int, int] = {}
        self.probing = False

    def decide(self, state: FleetState, v: int):
        self.pending.setdefault(v)
        return iter(())

    def decide_now(self, state: FleetState, v: int):
        return super().decide(state, v)

    def request(self, state: FleetState, v: int) -> bool:
        """Whether vehicle v's next decision holds a choice (then noted in :attr:`requests`)."""
        self.probing = True
        try:
            for _ in self.decide_now(state, v):
                pass
        finally:
            self.probing = False
        return v in self.requests

    def choose(self, state: FleetState, v: int, u: int, arcs: tuple[int, ...]) -> int:
        if not self.probing:
            return super().choose(state, v, u, arcs)
        s, cost, hop, busy = self.sense(state, v, u, arcs)
        if v not in self.requests:
            seen = self.memory.places(v, int(state.target[v]))
            self.requests[v] = (u, np.array(arcs), s, hop, busy, seen)
        return hop

    def wish(self, state_index: int, v: int, u: int, hop: int) -> int:
        a = self.actions.pop(v, hop)
        return hop if a == STAY else a


class _LearnedYield(_EnvController, LearnedYieldController):
    pass


class _RuleYield(_EnvController, QController):
    pass


class _EnvRecorder(Recorder):
    """Notes which vehicles entered an edge in conflict."""

    conflicted: list[int]

    def on_entry(self, v: int, arc: int, t: float) -> None:
        before = self.conflicts
        super().on_entry(v, arc, t)
        if self.conflicts > before:
            self.conflicted.append(v)


class _EnvEpisode(ControlledEpisode):
    """A controlled episode whose junction choices wait for the agents' actions."""

    def __init__(self, job: Job, sim: Simulator, network, cfg: RunConfig, yielding: bool) -> None:
        self.cfg, self.yielding = cfg, yielding
        super().__init__(job, sim, network)
        self.controller.reset_requests()
        self.recorder = _EnvRecorder(job.decision_window_s, math.inf)  # no trajectories: see state()
        self.recorder.conflicted = []
        self.weights = cfg.rewards
        n = self.state.n
        self.terms = {k: np.zeros(n) for k in REWARD_TERMS}
        self.served = np.zeros(n, dtype=bool)
        self.travel_s = np.zeros(n)
        """Simulated seconds each vehicle held a target since the last pause (``travel`` pays them)."""
        self.last_t = job.begin_s
        self.potential = None if cfg.sumo_shaping == "none" else TurnRouter(self.closures.truth, "traveltime")
        """Free-flow travel times under the true closures: the shaping potential's distances."""
        self.legs: dict[int, tuple[int, float]] = {}
        """Per vehicle with an open decision: its target arc then, and its distance d to it."""

    def make_controller(self, job: Job) -> _EnvController:
        """The executor whose junction choices wait for the agents' actions."""
        cls = _RuleYield if self.yielding else _LearnedYield
        return cls(self.network, self.router, QTable.zeros(1, self.cfg.q),
                   np.random.default_rng(job.seed), job.commit)

    def setup(self) -> None:
        self.edges = list(self.topology.arc_ids)
        self.limits = np.array(self.sim.speed_limits(self.edges))

    def control(self, t: float, entered: list[int], finished: list[int]) -> None:
        st, w = self.state, self.weights
        self.travel_s += (t - self.last_t) * (st.target >= 0)
        self.last_t = t
        if finished:  # services end only here
            open_before = st.status != _DONE
        super().control(t, entered, finished)
        if finished:
            for k in np.flatnonzero(open_before & (st.status == _DONE)):
                v = st.task_vehicle[k]
                self.terms["task"][v] += w.task
                self.served[v] = True
        if self.recorder.conflicted:
            for v in self.recorder.conflicted:
                self.terms["conflict"][v] += w.collision
            self.recorder.conflicted = []
        ctrl = self.controller
        pending, ctrl.pending = list(ctrl.pending), {}
        for v in pending:
            if st.target[v] >= 0 and not st.lost[v] and not ctrl.request(st, v):
                self.apply(ctrl.decide_now(st, v))

    def shape(self, deciding: Iterable[int], done: bool) -> None:
        """Pay the shaping term of each transition that ends now (``sumo_shaping``).

        A transition runs from a vehicle's decision to its next one, η·(d − γ·d′) with γ = 1 under
        ``paper``, both distances to the target it had when it decided (a re-dispatch mid-way charges
        no jump); it ends with d′ = 0 when the vehicle's service ends, it leaves the simulation or the
        episode is done. A truncated transition pays nothing; an unreachable target pays nothing.
        """
        if self.potential is None:
            return
        st, w = self.state, self.weights
        gamma = 1.0 if self.cfg.sumo_shaping == "paper" else w.gamma
        for v in [v for v in self.legs if self.served[v] or st.lost[v] or done]:
            d = self.legs.pop(v)[1]
            self.terms["shaping"][v] += w.eta * d if np.isfinite(d) else 0.0
        for v in deciding:
            here = st.arc[v]
            if v in self.legs:
                target, d = self.legs[v]
                d_next = self.potential.costs_to(target)[here]
                if np.isfinite(d) and np.isfinite(d_next):
                    self.terms["shaping"][v] += w.eta * (d - gamma * d_next)
            target = int(st.task_arc[st.target[v]])
            self.legs[v] = (target, float(self.potential.costs_to(target)[here]))

    def congested(self, arcs: np.ndarray, fraction: float) -> np.ndarray:
        """Whether each of ``arcs`` (−1: none) had a halting vehicle, or a mean speed under ``fraction``
        of its limit, in the last step."""
        out = np.zeros(len(arcs), dtype=bool)
        for i in np.flatnonzero(arcs >= 0):
            halting, speed = self.sim.edge_traffic(self.edges[arcs[i]])
            out[i] = halting > 0 or speed < fraction * self.limits[arcs[i]]
        return out


class SumoFleetEnv(ParallelEnv):
    """The SUMO fleet for PettingZoo users (see the module docstring).

    Args:
        config: the scenario and episode settings as for ``run`` (a :class:`RunConfig`;
            ``fleet``, ``tasks``, ``horizon_s``, ``closures``, ``commit``, ``demand``, ``q``'s state
            kind and sensing, ``rewards``, ``decision_window_s`` … apply), or a path or bundled name.
        yielding: keep the hand-written yielding rule (``pgmarl``'s executor) instead of learning it.
        congested_fraction: an edge whose mean speed is under this fraction of its limit is congested.
        own_process: run SUMO through traci in a child process instead of libsumo in this one.
        render_mode: None, ``"ansi"`` (text), ``"rgb_array"`` (a ``(size, size, 3)`` ``uint8`` map of
            the network, its closed edges, the open tasks and the fleet) or ``"human"`` (sumo-gui
            through traci, in a child process; needs a display).
        frame_px: the side of ``rgb_array`` frames in pixels.

    ``reset(options={"episode": k})`` plays episode k of the configuration's own seed: the tasks,
    depots and SUMO seed ``run`` draws for its episode k, for comparisons on the same episodes.
    """

    metadata = {"name": "pgmarl_sumo_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True,
                "render_fps": 4}
    #: the env whose episode holds this process's libsumo simulation
    _libsumo_holder: SumoFleetEnv | None = None

    def __init__(self, config: RunConfig | str | Path = "district10", *, yielding: bool = False,
                 congested_fraction: float = 0.5, own_process: bool = False,
                 render_mode: str | None = None, frame_px: int = 640) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}, "
                             f"not {render_mode!r}")
        if render_mode == "human" and not os.environ.get("DISPLAY"):
            raise ValueError("render_mode 'human' opens sumo-gui, which needs a display (DISPLAY is not "
                             "set): run under xvfb-run, or use 'rgb_array'")
        if not isinstance(config, RunConfig):
            from pgmarl_sumo.sumo_nets import BUNDLED, scenario_path

            config = RunConfig(scenario=scenario_path(config) if config in BUNDLED else Path(config))
        self.cfg = replace(config, strategies=("nexthop",), episodes=1, policy=None)
        self.prepared = prepare(self.cfg)
        self._depots = check_depots(self.cfg.depots, self.prepared.network)
        self.yielding, self.congested_fraction = yielding, congested_fraction
        self.own_process, self.render_mode, self.frame_px = own_process, render_mode, frame_px
        self.possible_agents = [f"agent_{i}" for i in range(self.cfg.fleet)]
        self.agents: list[str] = []
        self._obs_space = {a: MultiDiscrete(OBS_NVEC) for a in self.possible_agents}
        self._act_space = {a: Discrete(N_ACTIONS) for a in self.possible_agents}
        self.state_space = self._state_space()
        self._acted_at = np.zeros(self.cfg.fleet)
        """SUMO time of each agent's last action (the episode's begin before its first)."""
        self._segments = None
        self._rng = np.random.default_rng()
        self._scratch = tempfile.TemporaryDirectory(prefix="pgmarl-sumo-env-")  # removed at close or exit
        self._work = Path(self._scratch.name)
        self._steps = None
        self.episode: _EnvEpisode | None = None
        self.result: dict | None = None
        """The finished episode's ``run`` record (``episodes.csv`` metrics and ``tasks``; its
        ``trajectories`` are empty: the env does not sample them), else None."""

    @cache  # noqa: B019  (one space object per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> MultiDiscrete:
        return self._obs_space[agent]

    @cache  # noqa: B019
    def action_space(self, agent: str) -> Discrete:
        return self._act_space[agent]

    # --- the global state ---------------------------------------------------------------------------
    def _state_space(self) -> Box:
        """``Box`` of :meth:`state`: ``[elapsed_s, vehicles (N × 5), task slots (M × 4), closed (arcs)]``."""
        topo = self.prepared.network.topology
        n_tasks = len(self.prepared.plans[0][1])
        vehicle = [(-1, topo.n_arcs - 1), (-1, topo.n_nodes - 1), (0, 1), (-1, n_tasks - 1),
                   (0, max(VehicleStatus))]
        task = [(0, 1), (-1, topo.n_arcs - 1), (0, 1), (-1, self.cfg.fleet - 1)]
        bounds = np.array([(0, self.cfg.horizon_s), *vehicle * self.cfg.fleet, *task * n_tasks,
                           *[(0, 1)] * topo.n_arcs], dtype=np.float32)
        return Box(bounds[:, 0], bounds[:, 1], dtype=np.float32)

    def state(self) -> np.ndarray:
        """The global state (``float32``, :attr:`state_space`), for centralised critics.

        ``elapsed_s`` since the episode's begin; per fleet vehicle (:data:`VEHICLE_COLUMNS`) its place —
        the arc it is on and how far along it (``fraction`` of its length), or while it crosses a
        junction that junction (then ``arc`` is -1) — its target task (-1: none) and its
        :class:`VehicleStatus`; per task slot (:data:`TASK_COLUMNS`, slot k is task k of the episode)
        ``valid`` while the task is not done, its arc, its point's fraction along it and the vehicle
        committed to it (-1: none); a done task's slot is ``[0, -1, 0, -1]``, so the shape never
        changes; then per arc whether the platform knows it closed. Before the first reset, zeros.
        """
        out = np.zeros(self.state_space.shape, dtype=np.float32)
        ep = self.episode
        if ep is None:
            return out
        st, topo = ep.state, ep.topology
        n, m = st.n, len(st.tasks)
        vehicles = np.full((n, len(VEHICLE_COLUMNS)), -1.0)
        on_arc = st.arc >= 0
        crossing = on_arc & st.on_internal
        vehicles[:, 0] = np.where(on_arc & ~crossing, st.arc, -1)
        vehicles[:, 1] = np.where(crossing, topo.arc_dst[np.maximum(st.arc, 0)], -1)
        length = topo.arc_length[np.maximum(st.arc, 0)]
        vehicles[:, 2] = np.where(on_arc & ~crossing, np.clip(st.lane_pos / length, 0.0, 1.0), 0.0)
        vehicles[:, 3] = st.target
        vehicles[:, 4] = self._statuses()
        tasks = np.array([[1.0, a, t.pos / topo.arc_length[a], -1.0] for t, a in zip(st.tasks, st.task_arc,
                                                                                         strict=True)])
        tasks[:, 3] = st.task_vehicle
        tasks[st.status == TaskStatus.DONE] = (0.0, -1.0, 0.0, -1.0)
        out[0] = min(max(ep.last_t - ep.job.begin_s, 0.0), self.cfg.horizon_s)
        out[1:1 + vehicles.size] = vehicles.ravel()
        out[1 + vehicles.size:1 + vehicles.size + tasks.size] = tasks.ravel()
        out[1 + vehicles.size + tasks.size:] = topo.closed
        assert n * len(VEHICLE_COLUMNS) + m * len(TASK_COLUMNS) + topo.n_arcs + 1 == out.size
        return out

    def _statuses(self) -> np.ndarray:
        st = self.episode.state
        target = np.maximum(st.target, 0)
        serving = (st.target >= 0) & st.stop_set & (st.arc == st.task_arc[target])
        s = VehicleStatus
        return np.select([st.lost, ~st.on_road, st.target < 0, serving],
                         [s.LOST, s.PENDING, s.IDLE, s.SERVING], s.DRIVING)

    # --- episodes -------------------------------------------------------------------------------
    def _job(self, episode: int | None) -> Job:
        p = self.prepared
        if episode is None:
            seed = int(self._rng.integers(0, 2**31 - 1))
            plans = plan_episodes(replace(self.cfg, seed=seed), p.network, p.static, self._depots)
        else:  # the run's episode: the k-th child of the configuration's seed
            plans = plan_episodes(replace(self.cfg, episodes=episode + 1), p.network, p.static,
                                  self._depots)[episode:]
        job = episode_jobs(replace(p, plans=plans), self._work, {})[0][0]
        Path(job.out_dir).mkdir(parents=True, exist_ok=True)
        return job

    def reset(self, seed: int | None = None, options: dict | None = None):
        episode = (options or {}).get("episode")  # other keys are ignored, as PettingZoo's checker expects
        if episode is not None and (isinstance(episode, bool) or not isinstance(episode, int | np.integer)
                                    or episode < 0):
            raise ValueError(f"options['episode']: {episode!r} is not an episode index (an integer ≥ 0)")
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._stop()
        if not (self.own_process or self.render_mode == "human"):
            holder = SumoFleetEnv._libsumo_holder
            if holder is not None and holder is not self and holder._steps is not None:
                raise RuntimeError("another SumoFleetEnv's episode holds this process's libsumo simulation: "
                                   "close it first, or give own_process=True to run SUMO in a child process")
            SumoFleetEnv._libsumo_holder = self
        job = self._job(None if episode is None else int(episode))
        sim = Simulator(gui=self.render_mode == "human", own_process=self.own_process)
        self.episode = _EnvEpisode(job, sim, copy.deepcopy(self.prepared.network), self.cfg, self.yielding)
        self._acted_at[:] = job.begin_s
        self._steps = self.episode.steps()
        self.result = None
        self.agents = list(self.possible_agents)
        self._advance()
        obs, _, _, _, infos = self._outcome()
        return obs, infos

    def _advance(self) -> None:
        """Run SUMO until an agent must decide or the episode ends."""
        ctrl = self.episode.controller
        while self._steps is not None and not ctrl.requests:
            try:
                next(self._steps)
            except StopIteration as end:
                self.result = end.value
                self._stop()

    def _stop(self) -> None:
        if self._steps is not None:
            self._steps.close()  # closes the simulation
            self._steps = None
        if self.episode is not None:  # SUMO's output files of the episode
            shutil.rmtree(self.episode.job.out_dir, ignore_errors=True)
        if SumoFleetEnv._libsumo_holder is self:
            SumoFleetEnv._libsumo_holder = None

    def step(self, actions: dict):
        if not self.agents:
            return {}, {}, {}, {}, {}
        ep = self.episode
        ctrl, st = ep.controller, ep.state
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions: {sorted(map(str, unknown))[0]} is not a live agent "
                             f"(live: {', '.join(self.agents)})")
        chosen = {v: self._action(actions, self.possible_agents[v]) for v in ctrl.requests}
        for k in REWARD_TERMS:
            ep.terms[k][:] = 0.0
        ep.travel_s[:] = 0.0
        ep.served[:] = False
        ctrl.requests = {}
        self._acted_at[list(chosen)] = ep.last_t
        for v, a in chosen.items():
            ctrl.actions[v] = a
            if st.target[v] >= 0 and not st.lost[v]:
                ep.apply(ctrl.decide_now(st, v))
            ctrl.actions.pop(v, None)
        self._advance()
        return self._outcome()

    @staticmethod
    def _action(actions: dict, agent: str) -> int:
        """The deciding ``agent``'s action, checked."""
        if agent not in actions:
            raise ValueError(f"actions: no action for {agent}, which must decide")
        a = actions[agent]
        if isinstance(a, np.ndarray) and a.ndim == 0:
            a = a[()]
        if isinstance(a, bool | np.bool_) or not isinstance(a, int | np.integer) or not 0 <= a < N_ACTIONS:
            raise ValueError(f"actions[{agent!r}]: {a!r} is not an action; use an integer 0-4 "
                             f"({', '.join(ACTIONS)})")
        return int(a)

    def _outcome(self):
        ep = self.episode
        st, ctrl = ep.state, ep.controller
        ended = self._steps is None
        done = ended and ep.last_t < ep.job.end_s  # settled before the horizon: nothing left to do
        live = [(v, a) for v, a in enumerate(self.possible_agents) if a in self.agents]
        ep.terms["travel"][:] = ep.weights.step * ep.travel_s
        ep.shape(ctrl.requests, done)
        obs, infos = {}, {}
        for v, agent in live:
            o, mask = np.zeros(OBS_NVEC.size, dtype=np.int64), np.zeros(N_ACTIONS, dtype=np.int8)
            req = ctrl.requests.get(v)
            if req is None:
                mask[STAY] = 1
            else:
                u, arcs, s, hop, busy, seen = req
                compass = ep.topology.dir_arc[u]
                safe = np.maximum(compass, 0)
                exists = compass >= 0
                o[0] = s
                o[1:3] = divmod((s // 16), 3)
                o[3:7] = exists & ctrl.closures_at(ep.state, v, u).closed[safe]  # its own exits as they are
                o[7:11] = exists & np.isin(safe, list(busy))
                o[11:15] = ep.congested(compass, self.congested_fraction)
                mask[:4] = (arcs >= 0) & ~np.isin(arcs, list(seen))
                if not mask.any():
                    mask[hop] = 1
            obs[agent] = o
            infos[agent] = {"action_mask": mask, "acting": req is not None,
                            "duration_s": float(ep.last_t - self._acted_at[v]),
                            "subtask_done": bool(ep.served[v]),
                            "reward_terms": {k: float(ep.terms[k][v]) for k in REWARD_TERMS}}
        rewards = {a: float(sum(ep.terms[k][v] for k in REWARD_TERMS)) for v, a in live}
        terminations = {a: done or bool(st.lost[v]) for v, a in live}
        truncations = {a: ended and not done for _, a in live}
        self.agents = [a for v, a in live if not (ended or st.lost[v])]
        return obs, rewards, terminations, truncations, infos

    def render(self) -> str | np.ndarray | None:
        """``ansi``: SUMO time and, per agent, its edge, target task and whether it decides now;
        ``rgb_array``: the frame (:meth:`frame`); ``human``: nothing (sumo-gui draws itself)."""
        if self.render_mode in (None, "human") or self.episode is None:
            return None
        if self.render_mode == "rgb_array":
            return self.frame()
        ep = self.episode
        st, topo = ep.state, ep.topology
        lines = [f"t={ep.last_t:g}s tasks done {int((st.status == TaskStatus.DONE).sum())}/{len(st.tasks)}"]
        for v, agent in enumerate(self.possible_agents):
            edge = topo.arc_ids[st.arc[v]] if st.arc[v] >= 0 else "-"
            mark = " deciding" if v in ep.controller.requests else ""
            lines.append(f"{agent}: edge {edge} target {int(st.target[v])}{mark}")
        return "\n".join(lines)

    def frame(self) -> np.ndarray:
        """The network now as a ``(frame_px, frame_px, 3)`` ``uint8`` image: closed edges red (as they
        are, not as the platform knows them), open tasks as stars, the fleet as labelled circles (a
        vehicle crossing a junction at the junction; pending and lost ones left out)."""
        import pandas as pd
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        from pgmarl_sumo.analysis.figures import fleet_frame
        from pgmarl_sumo.sumo.adapter import edge_segments

        ep = self.episode
        st, topo = ep.state, ep.topology
        if self._segments is None:
            self._segments = edge_segments(self.prepared.network.net_file)
            self._shapes = {e: np.vstack((g[["x0", "y0"]], g[["x1", "y1"]].iloc[-1:])).astype(float)
                            for e, g in self._segments.groupby("edge", sort=False)}
        state = self.state()
        vehicles = state[1:1 + st.n * len(VEHICLE_COLUMNS)].reshape(st.n, -1)
        rows = []
        for v, (arc, junction, fraction, _, status) in enumerate(vehicles):
            if status in (VehicleStatus.PENDING, VehicleStatus.LOST):
                continue
            x, y = topo.xy[int(junction)] if arc < 0 else self._point(int(arc), fraction)
            rows.append((x, y, self.possible_agents[v]))
        open_ = [self._point(int(st.task_arc[k]), st.tasks[k].pos / topo.arc_length[st.task_arc[k]])
                 for k in np.flatnonzero(st.status != TaskStatus.DONE)]
        closed = [topo.arc_ids[a] for a in np.flatnonzero(ep.closures.truth.topology.closed)]
        done = int((st.status == TaskStatus.DONE).sum())
        fig = fleet_frame(self._segments, closed, pd.DataFrame(rows, columns=["x", "y", "label"]),
                          pd.DataFrame(open_, columns=["x", "y"]),
                          f"t = {ep.last_t - ep.job.begin_s:.0f} s, tasks done {done}/{len(st.tasks)}",
                          self.frame_px)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def _point(self, arc: int, fraction: float) -> tuple[float, float]:
        """The point ``fraction`` of the way along ``arc``'s shape."""
        shape = self._shapes[self.episode.topology.arc_ids[arc]]
        along = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(shape, axis=0).T))))
        at = fraction * along[-1]
        return float(np.interp(at, along, shape[:, 0])), float(np.interp(at, along, shape[:, 1]))

    def close(self) -> None:
        """End the simulation and remove the env's scratch folder."""
        self._stop()
        self._scratch.cleanup()
