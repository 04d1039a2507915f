"""``vrp``: a rolling-horizon vehicle-routing planner over every open task the platform knows.

At the platform's dispatch events it plans each vehicle's sequence of tasks
(:func:`pgmarl_sumo.allocation.vrp.solve`) and gives each free vehicle the first task of its sequence
as its target, under the run's commitment rule. A free vehicle starts from its position (the rest of
its edge plus the field from the edge's end, :meth:`~pgmarl_sumo.sumo.routes.TurnRouter.point_costs`);
a committed one from its task, once it has reached and served it. Costs are the router's fields under
the closures the platform knows, service times converted into the router's unit. The plan is solved
again when an event brings what it did not foresee (a task arrives or is given back, a vehicle is
lost or stalls, the platform learns of a closure, the costs change); a service end it foresaw gives
the vehicle the next task of its sequence. Legs are driven as ``hungarian-bfs-replan`` drives them.
``docs/strategies.md`` states the rules.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from pgmarl_sumo.allocation.assignment import hungarian
from pgmarl_sumo.allocation.vrp import Objective, VrpInstance, load, solve
from pgmarl_sumo.sumo.controllers import ReplanController
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.state import FleetState, TaskStatus


class VrpController(ReplanController):
    """``vrp``: targets from a vehicle-routing plan of every open task; legs as the re-planner's."""

    name = "vrp"
    #: what the plan minimises, the solver's effort and wall-clock limit per solve, and its seed (the
    #: episode sets them from its job)
    objective: Objective = "makespan"
    effort = 20
    time_limit_s = 2.0
    seed = 0

    def use(self, job: Job) -> None:
        super().use(job)
        self.objective, self.effort, self.time_limit_s = job.objective, job.vrp_effort, job.vrp_time_limit_s
        self.seed = job.seed

    def prepare(self, state: FleetState) -> None:
        load(self.objective)  # outside the controller's time, like the compiled kernels
        self.sequences: dict[int, list[int]] = {}
        """Per vehicle, its planned tasks in order (a committed vehicle's target first)."""
        self._facts: tuple | None = None
        """What the plan was made for: the vehicles it plans, the closures and costs it knew."""
        self._unplanned: set[int] = set()
        """Open tasks no vehicle could reach when the plan was made."""
        self.waits_for: dict[int, int] = {}
        """Free vehicles whose first planned task is not released yet: that task."""
        self.phantom_posts: dict[int, int] = {}
        """Vehicles whose plan holds a phantom: the arc of the first, where the vehicle waits once its
        tasks are done (:meth:`_solve`)."""
        self.solve_s: list[float] = []
        """Seconds of each solve."""
        self.timeouts = 0
        """Solves the wall-clock limit stopped (their plans depend on the machine's speed)."""
        limits, length = self.network.speed_limit, self.topology.arc_length
        self.cost_per_s = 1.0 if self.router.weight == "traveltime" or limits is None else \
            float((length * limits).sum() / length.sum())
        """Router cost of a second of service: 1 under travel times; under lengths the network's
        length-weighted mean speed limit (m/s)."""

    def assign(self, state: FleetState, free: np.ndarray) -> Iterator[tuple[int, int]]:
        """(vehicle, first task of its planned sequence or -1) for each free vehicle whose target
        changes; the plan is solved again unless it foresaw this event."""
        planners = np.flatnonzero((state.arc >= 0) & ~state.lost & ~state.stalled)
        tasks = self.planned_tasks(state)
        done = state.status == TaskStatus.DONE
        self.sequences = {v: [k for k in seq if not done[k]] for v, seq in self.sequences.items()}
        facts = (tuple(planners.tolist()), self.topology.version, id(self.router.step_cost),
                 self.plan_facts(state))
        foreseen = {k for seq in self.sequences.values() for k in seq} | self._unplanned
        if facts != self._facts or foreseen != set(tasks.tolist()):
            self._solve(state, planners, tasks)
            self._facts = facts
        pick = np.array([(self.sequences.get(v) or [-1])[0] for v in free.tolist()], dtype=np.int64)
        ahead = pick >= 0
        ahead[ahead] = state.status[pick[ahead]] == TaskStatus.FUTURE  # a target only from its release
        self.waits_for = dict(zip(free[ahead].tolist(), pick[ahead].tolist(), strict=True))
        pick[ahead] = -1
        news = (pick != state.target[free]) | (pick < 0) | state.parked[free]
        yield from zip(free[news].tolist(), pick[news].tolist(), strict=True)

    def planned_tasks(self, state: FleetState) -> np.ndarray:
        """The tasks the plan covers: those the platform knows of, open or held."""
        return np.flatnonzero((state.status == TaskStatus.OPEN) | (state.status == TaskStatus.ASSIGNED))

    def station(self, state: FleetState, v: int) -> int:
        """A vehicle whose first planned task is not released yet waits at the end of the edge before it
        (on its route there); any other waits where it is."""
        k = self.waits_for.get(v, -1)
        route = self.router.route(int(state.arc[v]), int(state.task_arc[k])) if k >= 0 else None
        return route[-2] if route is not None and len(route) >= 2 else -1

    def plan_facts(self, state: FleetState) -> object:
        """What else the plan depends on, beyond the vehicles, closures and costs (nothing here): a
        change of it solves the plan again."""
        return None

    def terminal(self, state: FleetState, ends: np.ndarray) -> np.ndarray | None:
        """``(ends,)`` what a plan pays for leaving a vehicle at the end of each arc of ``ends`` (the
        planners' starts, then the columns' arcs), in the router's unit; None: nothing (``vrp``)."""
        return None

    def phantoms(self, state: FleetState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Requests the plan imagines besides the tasks (none here): their arcs, positions, service
        times (s) and releases (s after the begin)."""
        empty = np.zeros(0)
        return np.zeros(0, dtype=np.int64), empty, empty, empty

    def _solve(self, state: FleetState, planners: np.ndarray, tasks: np.ndarray) -> None:
        """Plan ``tasks`` (open, or held by committed vehicles, which keep them first) and the
        :meth:`phantoms` over ``planners``; a vehicle is given only the tasks of its plan, the first
        phantom of which is kept in ``self.phantom_posts``."""
        committed = state.committed[planners] & (state.target[planners] >= 0)
        held = set(state.target[planners[committed]].tolist())
        todo = np.array([k for k in tasks.tolist() if k not in held], dtype=np.int64)
        pos = np.array([t.pos for t in state.tasks])
        service = np.array([t.service_s for t in state.tasks]) * self.cost_per_s
        arcs, at = state.arc[planners].copy(), state.lane_pos[planners].copy()
        free_at = np.zeros(planners.size)
        for i in np.flatnonzero(committed):  # a committed vehicle starts at its task, once served
            k = int(state.target[planners[i]])
            leg = self.router.point_costs([arcs[i]], [at[i]], [state.task_arc[k]], [pos[k]])[0, 0]
            free_at[i] = (leg if np.isfinite(leg) else 0.0) + service[k]
            arcs[i], at[i] = state.task_arc[k], pos[k]
        p_arc, p_pos, p_service, p_release = self.phantoms(state)
        ids = np.concatenate([todo, -1 - np.arange(p_arc.size)])  # a phantom i is column id -1 - i
        col_arc = np.concatenate([state.task_arc[todo], p_arc]).astype(np.int64)
        col_pos = np.concatenate([pos[todo], p_pos])
        col_service = np.concatenate([service[todo], p_service * self.cost_per_s])
        col_release = np.concatenate([state.release_s[todo], p_release])
        start = self.router.point_costs(arcs, at, col_arc, col_pos)
        reachable = np.isfinite(start).any(axis=0)  # a task no vehicle can reach stays open, unplanned
        self._unplanned = set(ids[~reachable & (ids >= 0)].tolist())
        ids, start = ids[reachable], start[:, reachable]
        col_arc, col_pos = col_arc[reachable], col_pos[reachable]
        col_service, col_release = col_service[reachable], col_release[reachable]
        between = self.router.point_costs(col_arc, col_pos, col_arc, col_pos)
        np.fill_diagonal(between, 0.0)
        column = {k: j for j, k in enumerate(ids.tolist()) if k >= 0}
        initial = [[column[k] for k in self.sequences.get(v, []) if k in column] for v in planners.tolist()]
        began = time.perf_counter()
        release = np.maximum(col_release - state.elapsed_s, 0.0) * self.cost_per_s
        terminal = self.terminal(state, np.concatenate([arcs, col_arc]))
        routes, stopped = solve(VrpInstance(start, between, col_service, free_at, release, terminal),
                                self.objective, effort=self.effort, time_limit_s=self.time_limit_s,
                                seed=self.seed, initial=initial)
        self.solve_s.append(time.perf_counter() - began)
        self.timeouts += stopped
        self.sequences = {}
        self.phantom_posts = {}
        for i, (v, route) in enumerate(zip(planners.tolist(), routes, strict=True)):
            first = [int(state.target[v])] if committed[i] else []
            # a first leg the vehicle has no route for (the solver had to place an unreachable pair)
            legs = [int(ids[j]) for j in route] if not route or np.isfinite(start[i, route[0]]) else []
            self.sequences[v] = first + [k for k in legs if k >= 0]
            ahead = [j for j in route if ids[j] < 0] if legs else []
            if ahead:
                self.phantom_posts[v] = int(col_arc[ahead[0]])

    def stats(self) -> dict:
        solves = self.solve_s
        return {"replans": len(solves), "planner_timeouts": self.timeouts,
                "replan_median_s": float(np.median(solves)) if solves else float("nan")}


class PostedVrpController(VrpController):
    """``vrp`` whose vehicles without a task wait at posts (:meth:`post_arcs`), one vehicle per post,
    matched by route cost; the rows told where requests come from build on it."""

    def use(self, job: Job) -> None:
        super().use(job)
        self.job = job
        """The episode's job: :meth:`learn` reads its history."""

    def prepare(self, state: FleetState) -> None:
        super().prepare(state)
        self.learn()
        self.posts: dict[int, int] = {}
        """Free vehicles without a task: the arc each waits at."""

    def learn(self) -> None:
        """Where the posts are, from the job's history, on the network as the episode starts (the
        closures in force then applied: posts only on edges the fleet can use)."""
        raise NotImplementedError

    def post_arcs(self, state: FleetState) -> np.ndarray:
        """The arcs at whose ends vehicles without a task wait now."""
        raise NotImplementedError

    def assign(self, state: FleetState, free: np.ndarray) -> Iterator[tuple[int, int]]:
        picks = list(super().assign(state, free))
        idle = np.array([v for v in free.tolist() if not self.sequences.get(v)], dtype=np.int64)
        self.posts = self.place(state, idle) if idle.size else {}
        yield from picks

    def place(self, state: FleetState, idle: np.ndarray) -> dict[int, int]:
        """Where each of the ``idle`` vehicles waits (vehicle: arc): one per post, matched by route cost."""
        posts = self.post_arcs(state)
        if not posts.size:
            return {}
        pick = hungarian(self.router.cost_matrix(state.arc[idle], posts))
        return {int(v): int(posts[c]) for v, c in zip(idle, pick, strict=True) if c >= 0}

    def station(self, state: FleetState, v: int) -> int:
        return self.posts.get(v, -1)
