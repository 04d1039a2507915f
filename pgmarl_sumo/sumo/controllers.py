"""How our strategies drive the fleet in SUMO: pure deciders over the fleet state.

A controller reads the :class:`~pgmarl_sumo.sumo.state.FleetState`, the network and
the router and yields :mod:`~pgmarl_sumo.sumo.decisions`; the episode loop applies
each one before the controller goes on, so a later choice sees the earlier ones.
Controllers never touch the simulator. Targets come from one dispatch for every
strategy (:meth:`Controller.assign`: Hungarian over turn-graph route costs, under
the run's commitment and tie rules); route strategies fix a route at dispatch,
edge-by-edge ones choose the edge after each junction (``pgmarl`` with its Q-table,
``nexthop`` the best drivable move: the no-learning control). The pgmarl executors
decide in :mod:`~pgmarl_sumo.sumo.hop_kernel`; the methods here are the reference it
repeats. ``docs/strategies.md`` states every driving rule.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Literal

import numba
import numpy as np

from pgmarl_sumo.allocation.assignment import hungarian
from pgmarl_sumo.core.loops import LoopMemory
from pgmarl_sumo.core.observation import STATE_KINDS, encode_one
from pgmarl_sumo.core.qtable import QTable, greedy_action
from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.sumo import hop_kernel
from pgmarl_sumo.sumo.adapter import SumoNetwork
from pgmarl_sumo.sumo.decisions import Assign, Decision, Hop, Park, Route
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.state import FleetState

#: when a vehicle keeps its task: from dispatch, or from the moment its service stop is set
Commit = Literal["late", "dispatch"]
#: what the dispatch does among equally good assignments: keep the tasks vehicles hold, or take the
#: solver's pick
Ties = Literal["held", "solver"]
#: under ``ties="held"`` a held task's cost c counts ``TIE_TOLERANCE * (1 + c)`` less: assignments whose
#: costs differ by less than that per kept task count as equal (far below a millimetre or a
#: millisecond on a city's routes, far above the rounding of their sums)
TIE_TOLERANCE = 1e-9
#: an edge-by-edge vehicle plans past chosen edges shorter than this (m)
LOOKAHEAD_M = 30.0


class Controller:
    """Shared dispatch; subclasses decide how a dispatched vehicle drives."""

    name = ""
    #: whether the platform re-plans and dispatches when it learns of a closure change
    sees_closures = True
    #: the closures as they are (the episode sets it; None: as the platform knows them)
    truth: Topology | None = None
    #: dispatch keeps a vehicle on its task unless another assignment saves more than this fraction of
    #: its route cost to it (the episode sets it)
    switch_margin = 0.0
    #: among equally good assignments, keep the held tasks or take the solver's pick (the episode sets it)
    ties: Ties = "held"
    #: whether its jobs carry the training episodes' requests (``Job.history``)
    uses_history = False
    #: whether its jobs carry the run's arrival process (``Job.arrivals``, ``Job.hotspots``)
    uses_process = False

    def __init__(self, network: SumoNetwork, router: TurnRouter, commit: Commit = "late") -> None:
        self.network = network
        self.topology = network.topology
        self.router = router
        self.commit = commit

    def use(self, job: Job) -> None:
        """Take the dispatch rules of the episode's job (the episode calls it)."""
        self.switch_margin = job.switch_margin
        self.ties = job.ties

    def stats(self) -> dict:
        """Planner figures the episode reports (none by default)."""
        return {}

    def station(self, state: FleetState, v: int) -> int:
        """The arc at whose end free vehicle v, given no task, waits (-1: where it is, the default)."""
        return -1

    def closures_at(self, state: FleetState, v: int, u: int) -> Topology:
        """The closures vehicle v goes by at junction u: as they are at the junction it is heading into
        (it sees its exits), elsewhere as the platform knows them."""
        own = self.truth is not None and state.arc[v] >= 0 and self.topology.arc_dst[state.arc[v]] == u
        return self.truth if own else self.topology

    def cut(self, state: FleetState, v: int) -> bool:
        """Whether vehicle v's route ahead enters a closed edge as v sees them: its next edge (an exit of
        the junction it is heading into) as it is, the edges after it as the platform knows them."""
        ahead = state.route_ahead(v)
        if not ahead:
            return False
        truth = self.topology if self.truth is None else self.truth
        return bool(truth.closed[ahead[0]] or self.topology.closed[list(ahead)].any())

    def driving(self, state: FleetState, v: int) -> bool:
        """Whether vehicle v is on its way to its target and may still choose its way (not parked, not
        crossing a junction, not on the task edge with its stop set)."""
        k = state.target[v]
        return bool(k >= 0 and not state.parked[v] and not state.lost[v] and not state.on_internal[v]
                    and not (state.stop_set[v] and state.arc[v] == state.task_arc[k]))

    def assign(self, state: FleetState, free: np.ndarray) -> Iterator[tuple[int, int]]:
        """(vehicle, task or -1) by Hungarian over route lengths, for each free vehicle but those that
        keep driving to the target they have. The task a vehicle holds costs it less: by the switching
        margin, and under ``ties="held"`` by the tie tolerance."""
        tasks = state.open_tasks()
        pick = np.full(free.size, -1)
        if tasks.size:
            cost = self.router.cost_matrix(state.arc[free], state.task_arc[tasks])
            held = state.target[free]
            col = np.searchsorted(tasks, held).clip(max=tasks.size - 1)
            rows = np.flatnonzero((held >= 0) & (tasks[col] == held))
            kept = cost[rows, col[rows]]
            reachable = np.where(np.isfinite(kept), kept, 0.0)  # an unreachable held task stays at inf
            tie = TIE_TOLERANCE * (1.0 + reachable) if self.ties == "held" else 0.0
            cost[rows, col[rows]] = kept * (1.0 - self.switch_margin) - tie
            pick = hungarian(cost)
            pick = np.where(pick >= 0, tasks[pick], -1)
        news = (pick != state.target[free]) | (pick < 0) | state.parked[free]
        yield from zip(free[news].tolist(), pick[news].tolist(), strict=True)

    def prepare(self, state: FleetState) -> None:
        """Once the fleet is inserted, before the first decision (the default needs nothing)."""

    def start(self, state: FleetState, v: int) -> Iterator[Decision]:
        """Decisions for a vehicle that was just given a new target."""
        raise NotImplementedError

    def on_closure(self, state: FleetState) -> Iterator[Decision]:
        """The platform learned of a closure change (the loop dispatches afterwards): re-decide every
        vehicle whose route ahead it cuts (:meth:`cut`)."""
        return self.resee(state, range(state.n))

    def resee(self, state: FleetState, vehicles) -> Iterator[Decision]:
        """A closure started at the junction ``vehicles`` are heading into (each sees it at once):
        re-decide those on their way whose route ahead it cuts (none, for a strategy blind to closures)."""
        if not self.sees_closures:
            return
        for v in vehicles:
            if self.driving(state, v) and self.cut(state, v):
                yield from self.redecide(state, v)

    def redecide(self, state: FleetState, v: int) -> Iterator[Decision]:
        """Decisions for a vehicle on its way whose route ahead was cut."""
        raise NotImplementedError

    def on_enter(self, state: FleetState, vehicles: list[int]) -> Iterator[Decision]:
        """Vehicles entered a new edge; route strategies do nothing."""
        return iter(())


class RouteController(Controller):
    """``hungarian-bfs``: a BFS route and the service stop fixed at dispatch."""

    name = "hungarian-bfs"
    sees_closures = False

    def plan(self, state: FleetState, v: int, replace: bool = False, serve: bool = False) -> Route:
        """The shortest route to v's target (a loop round the block if the task point is behind);
        the service stop is set now under dispatch commitment, or when the task edge is next."""
        source, target = int(state.arc[v]), int(state.task_arc[state.target[v]])
        options = []
        # on the task edge, a second option loops round the block (a route that leaves the edge first);
        # elsewhere every route leaves its first edge, so the two options would be one
        for leave_first in (False, True) if source == target else (False,):
            route = self.router.route(source, target, leave_first=leave_first)
            if route is not None and self.sees_closures:
                route = self.seen_route(state, v, route)
            if route is None:
                break
            options.append(tuple(route))
        serve = serve or self.commit == "dispatch" or (bool(options) and len(options[0]) <= 2)
        return Route(v, tuple(options), serve=serve, replace=replace)

    def seen_route(self, state: FleetState, v: int, route: list[int]) -> list[int] | None:
        """``route`` (the platform's shortest), unless its next edge is an exit of the junction v is heading
        into that v sees closed: then the route through the open exit cheapest to the target from there."""
        truth = self.truth
        if truth is None or len(route) < 2 or not truth.closed[route[1]] or state.arc[v] != route[0]:
            return route
        to_task, step = self.router.costs_to(route[-1]), self.router.step_cost
        exits = [int(b) for b in self.network.next_arcs(route[0])
                 if not truth.closed[b] and np.isfinite(to_task[b])]
        if not exits:
            return None
        hop = min(exits, key=lambda b: step[b] + to_task[b])
        return [route[0], *self.router.route(hop, route[-1])]

    def start(self, state: FleetState, v: int) -> Iterator[Decision]:
        yield self.plan(state, v)

    def on_enter(self, state: FleetState, vehicles: list[int]) -> Iterator[Decision]:
        """Late commitment: set the service stop once the task edge is next; a vehicle that sees its next
        edge closed re-plans (:meth:`resee`)."""
        replanned = set()
        for d in self.resee(state, vehicles):
            replanned.add(d.vehicle)
            yield d
        for v in vehicles:
            if v not in replanned and state.target[v] >= 0 and not state.stop_set[v] \
                    and len(state.route_ahead(v)) <= 1:
                yield self.plan(state, v, serve=True)

    def redecide(self, state: FleetState, v: int) -> Iterator[Decision]:
        yield self.plan(state, v, replace=True)


class ReplanController(RouteController):
    """``hungarian-bfs-replan``: re-plan routes cut by a closure change."""

    name = "hungarian-bfs-replan"
    sees_closures = True


class EdgeController(Controller):
    """Edge-by-edge driving: subclasses choose the compass move.

    A decision touches a handful of arcs, so it runs on Python tuples of the
    network built once (each arc's exits, the compass move of each direction
    at its end) rather than on numpy arrays.
    """

    #: choose among compass moves even when the best drivable edge has no compass direction
    compass_only = False

    def __init__(self, network: SumoNetwork, router: TurnRouter, commit: Commit = "late") -> None:
        super().__init__(network, router, commit)
        topo, succ = self.topology, network.successors
        self._dst, self._src = topo.arc_dst.tolist(), topo.arc_src.tolist()
        self._length = topo.arc_length.tolist()
        indptr, indices = succ.indptr.tolist(), succ.indices.tolist()
        self._exits = [tuple(indices[indptr[a]:indptr[a + 1]]) for a in range(topo.n_arcs)]
        ahead = topo.dir_arc[topo.arc_dst]
        self._compass_table = np.where(network.turn_ok & (ahead >= 0), ahead, -1).astype(np.int64)
        """``(arcs, 4)`` the arc of each compass move at arc a's end (-1: none or no connection)."""
        self._compass = [tuple(row) for row in self._compass_table.tolist()]

    def start(self, state: FleetState, v: int) -> Iterator[Decision]:
        """Decide now, unless the vehicle is crossing a junction (it decides on entry)."""
        if not state.on_internal[v]:
            yield from self.decide(state, v)

    def on_enter(self, state: FleetState, vehicles: list[int]) -> Iterator[Decision]:
        for v in vehicles:
            if state.lost[v]:
                continue
            if state.target[v] < 0:
                yield from self.idle(state, v)
            elif not (state.stop_set[v] and state.arc[v] == state.task_arc[state.target[v]]):
                yield from self.decide(state, v)

    def idle(self, state: FleetState, v: int) -> Iterator[Decision]:
        """A vehicle without a target entered an edge: it parks until the next dispatch."""
        yield Park(v)

    def redecide(self, state: FleetState, v: int) -> Iterator[Decision]:
        return self.decide(state, v)

    def moves(self, a: int, closures: Topology | None = None) -> tuple[int, tuple[int, ...]]:
        """(junction at arc a's end, arc of each feasible compass move from a, or -1), open under
        ``closures`` (default: as the platform knows them)."""
        closed = (self.topology if closures is None else closures).closed_arcs()
        return self._dst[a], tuple(-1 if b in closed else b for b in self._compass[a])

    def decide(self, state: FleetState, v: int) -> Iterator[Decision]:
        """Choose the edge after the current one (and after that while the chosen edge is short,
        so a vehicle never drives off the end of its route between two decisions)."""
        t_arc = int(state.task_arc[state.target[v]])
        route, choices = [int(state.arc[v])], 0
        while True:
            nxt = self.step(state, v, route[-1])
            choices += 1
            if nxt < 0:
                break
            route.append(nxt)
            if nxt == t_arc or self._length[nxt] >= LOOKAHEAD_M or len(route) > 4:
                break
        if len(route) == 1:
            yield Park(v, choices=choices)
            return
        detour = (*route[:-1], self.fallback(state, v, route[-2], avoid=t_arc)) if route[-1] == t_arc else ()
        yield Hop(v, tuple(route), detour, choices=choices)

    def step(self, state: FleetState, v: int, a: int) -> int:
        """The arc vehicle v takes after arc a: the task edge at its junction, else the policy's move."""
        seen = self.closures_at(state, v, self._dst[a])
        u, arcs = self.moves(a, seen)
        t_arc = int(state.task_arc[state.target[v]])
        if self._src[t_arc] == u and t_arc not in seen.closed_arcs() \
                and t_arc in self._exits[a] and not self.yields(state, v, t_arc):
            return t_arc
        nxt = self.fallback(state, v, a)
        if any(b >= 0 for b in arcs) and (nxt in arcs or self.compass_only):
            nxt = arcs[self.choose(state, v, u, arcs)]
        return nxt

    def yields(self, state: FleetState, v: int, arc: int) -> bool:
        """Whether vehicle v leaves ``arc`` to a teammate (edge-by-edge base: never)."""
        return False

    def fallback(self, state: FleetState, v: int, a: int, avoid: int = -1) -> int:
        """The connected open edge nearest the target along the turn graph, else any connected edge."""
        nxt = self._exits[a]
        if len(nxt) > 1:
            nxt = tuple(b for b in nxt if b != avoid)
        if not nxt:
            return -1
        closed = self.closures_at(state, v, self._dst[a]).closed_arcs()
        open_ = [b for b in nxt if b not in closed]
        if not open_:
            return nxt[0]
        to_task = self.router.costs_to(int(state.task_arc[state.target[v]]))
        return min(open_, key=to_task.__getitem__)

    def choose(self, state: FleetState, v: int, u: int, arcs: tuple[int, ...]) -> int:
        """Index (0–3) of the compass move vehicle v takes among the feasible ``arcs`` at junction u."""
        raise NotImplementedError


class GreedyController(EdgeController):
    """``greedy``: Manhattan-nearest open task, the move that gets closest to it."""

    name = "greedy"
    compass_only = True

    def nearest(self, state: FleetState, v: int) -> int:
        tasks = state.open_tasks()
        if tasks.size == 0:
            return -1
        topo = self.topology
        here = topo.xy[topo.arc_dst[state.arc[v]]]
        task_xy = topo.xy[topo.arc_src[state.task_arc[tasks]]]
        return int(tasks[np.argmin(np.abs(task_xy - here).sum(axis=1))])

    def assign(self, state: FleetState, free: np.ndarray) -> Iterator[tuple[int, int]]:
        """Each free vehicle its nearest open task, chosen after the previous vehicle started."""
        for v in free:
            yield int(v), self.nearest(state, int(v))

    def idle(self, state: FleetState, v: int) -> Iterator[Decision]:
        k = self.nearest(state, v)
        if k < 0:
            yield Park(v)
        else:
            yield Assign(v, k)
            yield from self.decide(state, v)

    def decide(self, state: FleetState, v: int) -> Iterator[Decision]:
        if not state.committed[v]:
            yield Assign(v, self.nearest(state, v))
        if state.target[v] >= 0:
            yield from super().decide(state, v)

    def choose(self, state: FleetState, v: int, u: int, arcs: tuple[int, ...]) -> int:
        topo, arcs = self.topology, np.asarray(arcs)
        goal = topo.xy[topo.arc_src[state.task_arc[state.target[v]]]]
        ends = topo.xy[topo.arc_dst[np.maximum(arcs, 0)]]
        dist = np.where(arcs >= 0, np.abs(ends - goal).sum(axis=1), np.inf)
        return int(np.argmin(dist))


class QController(EdgeController):
    """``pgmarl``: the learned Q-tables on the live PG-MARL observation."""

    name = "pgmarl"
    #: the hand-written yielding rule (off: the table alone decides when to give way)
    yielding = True
    #: decide through :mod:`~pgmarl_sumo.sumo.hop_kernel` (off, or where a subclass overrides a method
    #: the kernel repeats: these Python methods)
    compiled = True

    def __init__(self, network: SumoNetwork, router: TurnRouter, policy: QTable,
                 rng: np.random.Generator, commit: Commit = "late") -> None:
        super().__init__(network, router, commit)
        self.policy = policy
        self.rng = rng
        self.memory = LoopMemory(window=None)
        self._claims: set[int] | None = None
        topo, succ = self.topology, network.successors
        self._net = (topo.arc_dst.astype(np.int64), topo.arc_src.astype(np.int64),
                     succ.indptr.astype(np.int64), succ.indices.astype(np.int64),
                     self._compass_table,
                     topo.dir_arc.astype(np.int64), np.asarray(topo.xy, dtype=np.float64),
                     float(topo.sign_tol))
        self._arc_length = topo.arc_length.astype(np.float64)
        cls = type(self)
        self.uses_table = cls.wish is QController.wish
        """The Q-table makes the choice (else the broadcast next hop, :meth:`NextHopController.wish`)."""
        self.compiled = self.compiled and cls.wish in (QController.wish, NextHopController.wish) and all(
            getattr(cls, m) is getattr(QController, m) for m in _KERNEL_REPEATS)
        cfg = policy.cfg
        self._policy = (np.ascontiguousarray(policy.q, dtype=np.float64), self.uses_table, self.yielding,
                        STATE_KINDS.index(cfg.state_kind), cfg.sensing == "static+teammates")
        self._stamp = np.zeros((0, topo.n_arcs), dtype=np.int32)
        """Loop memory of the compiled path: arc b was chosen by vehicle v since its target changed
        where ``_stamp[v, b] == _epoch[v]``."""
        self._epoch, self._last_target = np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int64)
        self._draws, self._cursor = np.zeros(0), np.zeros(1, dtype=np.int64)
        """The compiled path's block of ``rng.random`` draws, used in order from ``_cursor[0]``."""

    def prepare(self, state: FleetState) -> None:
        """Size the compiled path's loop memory for ``state``'s fleet and load the kernel for its
        argument types (compiling it on a machine's first run), outside the controller's time."""
        n = state.n
        self._stamp = np.zeros((n, self.topology.n_arcs), dtype=np.int32)
        self._epoch, self._last_target = np.zeros(n, dtype=np.int32), np.full(n, -1, dtype=np.int64)
        if self.compiled:  # a field is a column of the router's array
            column = np.zeros((self.topology.n_arcs, 2))[:, 0]
            hop_kernel.decide.compile(tuple(numba.typeof(x) for x in self._kernel_args(state, 0, 0, column)))

    def _kernel_args(self, state: FleetState, v: int, t_arc: int, to_task: np.ndarray) -> tuple:
        truth = self.topology if self.truth is None else self.truth
        return (v, LOOKAHEAD_M, self._arc_length, (*self._net, self.router.step_cost, to_task),
                (self.topology.closed, truth.closed, self.topology.blocked_bits(), truth.blocked_bits(),
                 self.truth is not None),
                (state.arc, state.route_end, state.parked, state.target), self._policy,
                (self._stamp, self._epoch, self._last_target), self._draws, self._cursor, t_arc)

    def decide(self, state: FleetState, v: int) -> Iterator[Decision]:
        if not self.compiled:
            yield from super().decide(state, v)
            return
        if self._stamp.shape[0] != state.n:
            self.prepare(state)
        if self.uses_table and self._draws.size - self._cursor[0] < hop_kernel.MAX_DRAWS:
            self._draws = np.concatenate((self._draws[self._cursor[0]:], self.rng.random(4096)))
            self._cursor[0] = 0
        t_arc = int(state.task_arc[state.target[v]])
        args = self._kernel_args(state, v, t_arc, self.router.costs_to(t_arc))
        route, detour, choices = hop_kernel.decide(*args)
        if route.size == 0:
            yield Park(v, choices=choices)
        else:
            yield Hop(v, tuple(route.tolist()), tuple(detour.tolist()), choices=choices)

    def step(self, state: FleetState, v: int, a: int) -> int:
        self._claims = None  # the fleet's claims are read afresh for each choice
        return super().step(state, v, a)

    def claimed(self, state: FleetState, v: int) -> set[int]:
        """Edges other moving fleet vehicles are on or have chosen next (broadcast intentions); a
        parked vehicle stands off the road and claims nothing. Read once per :meth:`step`."""
        if self._claims is None:
            moving = (state.arc >= 0) & ~state.parked
            moving[v] = False
            self._claims = set(np.concatenate((state.arc[moving], state.route_end[moving])).tolist())
            self._claims.discard(-1)
        return self._claims

    def yields(self, state: FleetState, v: int, arc: int) -> bool:
        """A teammate on ``arc`` or heading into it has it first (its task edge included)."""
        return self.yielding and arc in self.claimed(state, v)

    def sense(self, state: FleetState, v: int, u: int, arcs: tuple[int, ...]
              ) -> tuple[int, list[float], int, set[int]]:
        """What vehicle v sees at junction u: ``(state index, cost of each feasible move to the
        task edge (inf: none), the best move, claimed edges)``."""
        cfg = self.policy.cfg
        t_arc = int(state.task_arc[state.target[v]])
        # the broadcast potential on the turn graph: cost of each feasible move to the task edge
        to_task, step_cost = self.router.costs_to(t_arc), self.router.step_cost
        cost = [float(step_cost[b] + to_task[b]) if b >= 0 else math.inf for b in arcs]
        hop = cost.index(min(cost))
        busy = self.claimed(state, v)
        s = encode_one(self.closures_at(state, v, u), u, self._src[t_arc], cfg.state_kind, cfg.sensing,
                       move=hop if math.isfinite(cost[hop]) else 4, teammate_arcs=busy)
        return s, cost, hop, busy

    def choose(self, state: FleetState, v: int, u: int, arcs: tuple[int, ...]) -> int:
        k = int(state.target[v])
        s, cost, hop, busy = self.sense(state, v, u, arcs)
        wish = self.wish(s, v, u, hop)
        fresh = [b >= 0 and not self.memory.seen(v, b, k) for b in arcs]
        # "stay" or a blocked move cannot be driven at a junction, and re-entering an edge already
        # driven towards this target is a loop (of any length): then follow the broadcast potential
        pick = wish if wish < 4 and fresh[wish] else hop
        # yielding: an edge a teammate is on or heading into is left to it while another move exists
        # that does not close a loop
        free = [i for i, b in enumerate(arcs) if fresh[i] and b not in busy]
        if self.yielding and arcs[pick] in busy and free:
            pick = min(free, key=cost.__getitem__)
        self.memory.visit(v, arcs[pick], k)
        return pick

    def wish(self, state_index: int, v: int, u: int, hop: int) -> int:
        """The move vehicle v's policy prefers at junction u: the Q-table's best in this state (ties at
        random)."""
        return greedy_action(self.policy.rows([v], [state_index])[0], self.rng)


class LearnedYieldController(QController):
    """``pgmarl-learned-yield``: the pgmarl executor without the yielding rule; the table's teammate
    bits (and, in training, the conflict penalty) decide when to give way."""

    name = "pgmarl-learned-yield"
    yielding = False


class NextHopController(QController):
    """``nexthop``: the pgmarl executor with the Q choice replaced by the shortest-path hop (no learning)."""

    name = "nexthop"

    def wish(self, state_index: int, v: int, u: int, hop: int) -> int:
        return hop


#: the methods :mod:`~pgmarl_sumo.sumo.hop_kernel` repeats (with ``wish``)
_KERNEL_REPEATS = ("decide", "step", "fallback", "moves", "closures_at", "choose", "sense", "claimed",
                   "yields")
