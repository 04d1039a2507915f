"""How each strategy drives the fleet in SUMO.

Two families share the dispatch rule (Hungarian assignment over shortest
route lengths on the turn graph (:mod:`pgmarl_sumo.sumo.routes`) from each
free vehicle's edge to each open task
edge, run at the start and whenever a service ends):

- **route strategies** fix a whole shortest route at dispatch and set the service
  stop at once. ``hungarian-bfs`` (the paper's baseline) is then blind to later
  closures: a vehicle whose route is cut waits at the closure (SUMO may
  teleport it after ``time-to-teleport``). ``hungarian-bfs-replan`` re-plans
  the routes that a closure change cuts, and re-dispatches a vehicle whose
  task it cut off.
- **edge-by-edge strategies** decide at every edge entry which edge to take at
  the junction ahead, keeping the SUMO route one edge ahead. Moves are the
  compass arcs of the Topology that are open and connected from the current
  edge (a vehicle cannot stand still at a junction, so ``stay`` is never
  chosen while a move exists). At the task edge's from-junction the vehicle
  takes the task edge. ``pgmarl`` picks the move with the highest Q-value for
  its PG-MARL observation (targets broadcast by the platform's Hungarian
  dispatch; live closures in O_local; with teammate sensing a fleet vehicle on
  or heading into the adjacent edge sets the bit). The broadcast potential is
  the route cost from each edge to the task edge on the turn graph, so the
  ``next-hop-sign`` points along the best *drivable* move (turn restrictions
  and closures included). When the policy's best action is ``stay`` or a move
  that is closed or not connected — neither can be driven at a junction — or
  one that re-enters an edge of its last four decisions (a loop), the vehicle
  takes that best drivable move instead. Yielding (the SUMO counterpart of the
  grid's shield): a move onto an edge another fleet vehicle is on or has chosen
  next — intentions the fleet broadcasts — gives way to the best drivable move
  onto a free edge, where one exists. ``greedy`` heads for the
  Manhattan-nearest open task and takes the move that brings it closest.

An edge-by-edge vehicle takes the connected open edge nearest its target
along the turn graph when that edge has no compass direction (irregular
junctions with more than four exits) or no compass move is open; with no
connected open edge at all it parks. ``greedy`` keeps to compass moves.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from allocation.assignment import hungarian
from pgmarl_sumo.observation import encode
from pgmarl_sumo.topology import DIRECTION_VECTORS


class Controller:
    """Shared dispatch; subclasses decide how a dispatched vehicle drives."""

    name = ""

    def __init__(self, episode) -> None:
        self.ep = episode
        self.router = episode.router

    # --- dispatch -------------------------------------------------------------------
    def route_arc(self, v: int) -> int:
        """The arc vehicle v's route is on now (also while it crosses a junction)."""
        ep = self.ep
        vid = ep.vehicles[v]
        edge = ep.sim.vehicle.getRoute(vid)[ep.sim.vehicle.getRouteIndex(vid)]
        return ep.topology.arc_index(edge)

    def candidates(self) -> np.ndarray:
        """Vehicles that may get a (new) target: on the road and not committed."""
        ep = self.ep
        return np.flatnonzero((ep.arc >= 0) & ~ep.committed & ~ep.lost)

    def dispatch(self) -> None:
        """Assign open tasks to candidate vehicles, then start or park each."""
        ep = self.ep
        free = self.candidates()
        if free.size == 0:
            return
        tasks = np.flatnonzero(ep.task_state == 0)
        arcs = np.array([self.route_arc(v) for v in free])
        ep.arc[free] = arcs
        d, _ = self.router.hops(arcs)
        pick = hungarian(d[:, ep.task_arc[tasks]]) if tasks.size else np.full(free.size, -1)
        for v, p in zip(free, pick, strict=True):
            new = tasks[p] if p >= 0 else -1
            if new < 0:
                ep.target[v] = -1
                ep.park(v)
            elif new != ep.target[v] or not self.driving(v):
                ep.target[v] = new
                ep.unpark(v)
                self.start(v)

    def driving(self, v: int) -> bool:
        """Whether vehicle v already follows a plan for its target."""
        return not self.ep.parked[v]

    def start(self, v: int) -> None:
        raise NotImplementedError

    def on_closure(self) -> None:
        """A closure changed; the default is to notice nothing."""

    def on_enter(self, vehicles: list[int]) -> None:
        """Vehicles entered a new edge; route strategies do nothing."""


class RouteController(Controller):
    """``hungarian-bfs``: a BFS route and the service stop fixed at dispatch."""

    name = "hungarian-bfs"
    replan = False

    def start(self, v: int) -> None:
        ep = self.ep
        k = ep.target[v]
        source, target = self.route_arc(v), int(ep.task_arc[k])
        ep.decisions += 1
        for leave_first in (False, True):
            route = self.router.route(source, target, leave_first=leave_first)
            if route is None:
                break
            ep.set_route(v, route)
            if ep.commit(v, k):
                return
        ep.target[v] = -1
        ep.park(v)

    def on_closure(self) -> None:
        if not self.replan:
            return
        ep = self.ep
        closed = ep.topology.closed
        for v in np.flatnonzero(ep.committed):
            vid = ep.vehicles[v]
            route = ep.sim.vehicle.getRoute(vid)
            ahead = [ep.topology.arc_index(e) for e in route[ep.sim.vehicle.getRouteIndex(vid) + 1:]]
            if closed[ahead].any():
                k = ep.target[v]
                ep.release(v)
                ep.target[v] = k
                ep.reroutes += 1
                self.start(v)
        self.dispatch()


class ReplanController(RouteController):
    """``hungarian-bfs-replan``: re-plan routes cut by a closure change."""

    name = "hungarian-bfs-replan"
    replan = True


class EdgeController(Controller):
    """Edge-by-edge driving: subclasses choose the compass move."""

    def __init__(self, episode) -> None:
        super().__init__(episode)
        topo = episode.topology
        self.task_node = topo.arc_src[episode.task_arc]
        self.rng = np.random.default_rng(episode.job.seed)

    def start(self, v: int) -> None:
        """Decide now, unless the vehicle is crossing a junction (it decides on entry)."""
        if not self.ep.on_internal[v]:
            self.ep.arc[v] = self.route_arc(v)
            self.decide(v)

    def driving(self, v: int) -> bool:
        return False

    def on_enter(self, vehicles: list[int]) -> None:
        ep = self.ep
        for v in vehicles:
            if ep.lost[v]:
                continue
            if ep.target[v] < 0 and not self.retarget(v):
                ep.park(v)
            elif not (ep.committed[v] and ep.arc[v] == ep.task_arc[ep.target[v]]):
                self.decide(v)

    def on_closure(self) -> None:
        self.dispatch()

    def retarget(self, v: int) -> bool:
        """Give an idle vehicle a target; the base rule gives none between dispatches."""
        return False

    def moves(self, a: int) -> tuple[int, np.ndarray]:
        """(junction at arc a's end, ``(4,)`` arc of each feasible compass move from a, or -1)."""
        ep = self.ep
        topo = ep.topology
        u = int(topo.arc_dst[a])
        arcs = topo.dir_arc[u].copy()
        ok = (arcs >= 0) & ep.network.turn_ok[a]
        ok[ok] = ~topo.closed[arcs[ok]]
        return u, np.where(ok, arcs, -1)

    def decide(self, v: int) -> None:
        """Choose the edge after the current one (and after that while the chosen edge is short,
        so a vehicle never drives off the end of its route between two decisions)."""
        ep = self.ep
        t_arc = int(ep.task_arc[ep.target[v]])
        route = [int(ep.arc[v])]
        while True:
            nxt = self.step(v, route[-1])
            ep.decisions += 1
            if nxt < 0:
                break
            route.append(nxt)
            if nxt == t_arc or ep.topology.arc_length[nxt] >= LOOKAHEAD_M or len(route) > 4:
                break
        if len(route) == 1:
            ep.release(v)
            ep.park(v)
        elif ep.set_route(v, route) and route[-1] == t_arc and not ep.commit(v, ep.target[v]):
            ep.set_route(v, route[:-1] + [self.fallback(v, route[-2], avoid=t_arc)])

    def step(self, v: int, a: int) -> int:
        """The arc vehicle v takes after arc a: the task edge at its junction, else the policy's move."""
        ep = self.ep
        u, arcs = self.moves(a)
        t_arc = int(ep.task_arc[ep.target[v]])
        if ep.topology.arc_src[t_arc] == u and not ep.topology.closed[t_arc] \
                and t_arc in ep.network.next_arcs(a) and not self.yields(v, t_arc):
            return t_arc
        nxt = self.fallback(v, a)
        if (arcs >= 0).any() and (nxt in arcs or self.compass_only):
            nxt = int(arcs[self.choose(v, u, arcs)])
        return nxt

    #: choose among compass moves even when the best drivable edge has no compass direction
    compass_only = False

    def yields(self, v: int, arc: int) -> bool:
        """Whether vehicle v leaves ``arc`` to a teammate (edge-by-edge base: never)."""
        return False

    def fallback(self, v: int, a: int, avoid: int = -1) -> int:
        """The connected open edge nearest the target along the turn graph, else any connected edge."""
        ep = self.ep
        nxt = ep.network.next_arcs(a)
        nxt = nxt[nxt != avoid] if nxt.size > 1 else nxt
        if nxt.size == 0:
            return -1
        open_ = nxt[~ep.topology.closed[nxt]]
        if open_.size == 0:
            return int(nxt[0])
        to_task = self.router.costs_to(int(ep.task_arc[ep.target[v]]))
        return int(open_[np.argmin(to_task[open_])])

    def choose(self, v: int, u: int, arcs: np.ndarray) -> int:
        raise NotImplementedError


class GreedyController(EdgeController):
    """``greedy``: Manhattan-nearest open task, the move that gets closest to it."""

    name = "greedy"
    compass_only = True

    def nearest(self, v: int) -> int:
        ep = self.ep
        tasks = np.flatnonzero(ep.task_state == 0)
        if tasks.size == 0:
            return -1
        xy = ep.topology.xy
        here = xy[ep.topology.arc_dst[ep.arc[v]]]
        return int(tasks[np.argmin(np.abs(xy[self.task_node[tasks]] - here).sum(axis=1))])

    def dispatch(self) -> None:
        ep = self.ep
        for v in self.candidates():
            if not self.retarget(v):
                ep.park(v)
            else:
                ep.unpark(v)
                self.start(v)

    def retarget(self, v: int) -> bool:
        self.ep.target[v] = self.nearest(v)
        return self.ep.target[v] >= 0

    def decide(self, v: int) -> None:
        if not self.ep.committed[v]:
            self.retarget(v)
        if self.ep.target[v] >= 0:
            super().decide(v)

    def choose(self, v: int, u: int, arcs: np.ndarray) -> int:
        topo = self.ep.topology
        goal = topo.xy[self.task_node[self.ep.target[v]]]
        ends = topo.xy[topo.arc_dst[np.maximum(arcs, 0)]]
        dist = np.where(arcs >= 0, np.abs(ends - goal).sum(axis=1), np.inf)
        return int(np.argmin(dist))


class QController(EdgeController):
    """``pgmarl``: the learned Q-tables on the live PG-MARL observation."""

    name = "pgmarl"

    def __init__(self, episode) -> None:
        super().__init__(episode)
        from pgmarl_sumo.policy_file import load_policy

        self.policy, _ = load_policy(episode.job.policy_file)
        self.recent: dict[int, deque] = {}

    def claimed(self, v: int) -> set[int]:
        """Edges other fleet vehicles are on or have chosen next (their broadcast intentions)."""
        ep = self.ep
        others = [w for w in range(len(ep.vehicles)) if w != v and ep.arc[w] >= 0]
        busy = {int(ep.arc[w]) for w in others}
        for w in others:
            busy.update(ep.topology.arc_index(e) for e in ep.sim.vehicle.getRoute(ep.vehicles[w])[-1:])
        return busy

    def yields(self, v: int, arc: int) -> bool:
        """A teammate on ``arc`` or heading into it has it first (its task edge included)."""
        return arc in self.claimed(v)

    def teammate_bits(self, u: int, busy: set[int]) -> int:
        if self.policy.cfg.sensing != "static+teammates":
            return 0
        arcs = self.ep.topology.dir_arc[u]
        return sum(1 << d for d in range(4) if arcs[d] >= 0 and int(arcs[d]) in busy)

    def choose(self, v: int, u: int, arcs: np.ndarray) -> int:
        ep = self.ep
        k = ep.target[v]
        # the broadcast potential on the turn graph: cost of each feasible move to the task edge
        to_task = self.router.costs_to(int(ep.task_arc[k]))
        step = ep.topology.arc_length if self.router.weight == "length" else np.ones(ep.topology.n_arcs)
        safe = np.maximum(arcs, 0)
        cost = np.where(arcs >= 0, step[safe] + to_task[safe], np.inf)
        hop = int(np.argmin(cost))
        kind = self.policy.cfg.state_kind
        if kind == "next-hop-sign":
            sx, sy = DIRECTION_VECTORS[hop] if np.isfinite(cost[hop]) else (0, 0)
            state = ((sx + 1) * 3 + (sy + 1)) * 16 + int(ep.topology.blocked_bits()[u])
        else:
            state = encode(ep.topology, np.array([u]), self.task_node[[k]],
                           np.zeros((1, ep.topology.n_nodes)), kind, "static")[0]
        busy = self.claimed(v)
        state |= self.teammate_bits(u, busy)
        q = self.policy.q[v % len(self.policy.q), state]
        best = np.flatnonzero(q == q.max())
        wish = int(self.rng.choice(best))
        recent = self.recent.setdefault(v, deque(maxlen=LOOP_MEMORY))
        # "stay" or a blocked move cannot be driven at a junction, and re-entering an edge of the
        # last few decisions is a loop: then follow the broadcast potential
        pick = wish if wish < 4 and arcs[wish] >= 0 and int(arcs[wish]) not in recent else hop
        # yielding: an edge a teammate is on or heading into is left to it while another move exists
        free = np.array([a >= 0 and int(a) not in busy for a in arcs])
        if int(arcs[pick]) in busy and free.any():
            pick = int(np.argmin(np.where(free, cost, np.inf)))
        recent.append(int(arcs[pick]))
        return pick


#: edges a pgmarl vehicle remembers for the loop breaker
LOOP_MEMORY = 4
#: an edge-by-edge vehicle plans past chosen edges shorter than this (m)
LOOKAHEAD_M = 30.0

CONTROLLERS = {c.name: c for c in (RouteController, ReplanController, GreedyController, QController)}


def make_controller(name: str, episode) -> Controller:
    """The controller of strategy ``name``; ``KeyError`` lists the valid names."""
    try:
        return CONTROLLERS[name](episode)
    except KeyError:
        valid = ", ".join([*CONTROLLERS, "sumo-taxi"])
        raise KeyError(f"unknown SUMO strategy {name!r}; valid: {valid}") from None
