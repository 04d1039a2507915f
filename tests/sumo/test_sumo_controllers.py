"""Controllers, dispatch and the episode loop on a lattice network through the fake simulator."""

from __future__ import annotations

import numpy as np
import pytest
from fake_sim import FakeSim, lattice_network

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.policy_file import save_policy
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.grid.strategies import QPolicy
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.sim import StepEvents
from pgmarl_sumo.sumo.state import FleetState, TaskStatus
from pgmarl_sumo.sumo.tasks import Task

OPEN_4X4 = ["....", "....", "....", "...."]


def arc(net, src, dst):
    """Edge id of the lattice arc between cells ``src`` and ``dst`` (row, col)."""
    return f"{src[0]},{src[1]}>{dst[0]},{dst[1]}"


def hop_policy(path, state_kind="next-hop-sign"):
    """A table that always takes the move the next-hop sign points at (no learning)."""
    from pgmarl_sumo.core.observation import N_STATES

    q = np.zeros((1, N_STATES, 5))
    for s in range(N_STATES):
        sx, sy = s // 16 // 3 - 1, s // 16 % 3 - 1
        move = {(0, 1): 0, (0, -1): 1, (-1, 0): 2, (1, 0): 3}.get((sx, sy))
        if move is not None:
            q[0, s, move] = 1.0
    cfg = QConfig(state_kind=state_kind, sensing="static+teammates")
    save_policy(path, QPolicy(q, cfg), RewardConfig(), "test")
    return str(path)


def run(strategy, tasks, depots, rows=OPEN_4X4, closures=(), policy=None, horizon=900.0, tmp_path=None,
        **job_options):
    net = lattice_network(rows)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tuple(tasks), depots=tuple(depots),
              closures=tuple(closures), static_closures=(), horizon_s=horizon, policy_file=policy,
              out_dir=str(tmp_path), **job_options)
    sim = FakeSim(net)
    ep = ControlledEpisode(job, sim=sim, network=net)
    return ep.run(), sim, ep


TASKS = [Task("a", "0,0>0,1", 50.0, 10.0), Task("b", "3,2>3,3", 50.0, 10.0), Task("c", "1,3>2,3", 50.0, 10.0)]
DEPOTS = [("2,0>2,1", 20.0), ("0,3>1,3", 20.0)]


@pytest.mark.parametrize("strategy", ["hungarian-bfs", "hungarian-bfs-replan", "greedy", "pgmarl"])
def test_every_strategy_serves_every_task(strategy, tmp_path):
    policy = hop_policy(tmp_path / "p.npz") if strategy == "pgmarl" else None
    result, sim, _ = run(strategy, TASKS, DEPOTS, policy=policy, tmp_path=tmp_path)
    assert result["tasks_done"] == 3 and result["success"]
    assert result["makespan_s"] < 900
    assert (result["tasks"].status == "done").all()
    # each task was served by the vehicle recorded for it
    assert set(result["tasks"].vehicle) <= {"insp0", "insp1"}


def test_hungarian_dispatch_sends_each_vehicle_to_its_cheaper_task(tmp_path):
    tasks = [Task("near0", "2,1>2,2", 50.0, 5.0), Task("near1", "1,3>2,3", 60.0, 5.0)]
    result, _, _ = run("hungarian-bfs", tasks, DEPOTS, tmp_path=tmp_path)
    served = dict(zip(result["tasks"].task_id, result["tasks"].vehicle, strict=True))
    assert served == {"near0": "insp0", "near1": "insp1"}


def test_a_task_point_behind_the_vehicle_is_reached_by_a_loop(tmp_path):
    tasks = [Task("behind", "2,0>2,1", 10.0, 5.0)]
    result, sim, _ = run("hungarian-bfs", tasks, DEPOTS[:1], tmp_path=tmp_path)
    assert result["tasks_done"] == 1
    assert result["distance_m"] > 150  # it left the edge and came back (here by a U-turn)


#: one shortest way from the depot to the task: north, then east along row 0 (walls in the middle)
RING = ["....", ".##.", "...."]
RING_TASK = Task("far", "0,2>0,3", 50.0, 5.0)
RING_CUT = Closure("0,1>0,2", 5.0)


def test_the_blind_planner_waits_at_a_closure_and_the_replanner_drives_round_it(tmp_path):
    depots = [("2,0>1,0", 10.0)]
    blind, _, _ = run("hungarian-bfs", [RING_TASK], depots, rows=RING, closures=[RING_CUT], horizon=400,
                      tmp_path=tmp_path)
    replan, sim, ep = run("hungarian-bfs-replan", [RING_TASK], depots, rows=RING, closures=[RING_CUT],
                          horizon=400, tmp_path=tmp_path)
    assert replan["tasks_done"] == 1 and replan["reroutes"] >= 1
    assert blind["tasks_done"] == 0
    assert all(edge != RING_CUT.target for _, _, edge in sim.entries)


def test_a_vehicle_stuck_at_a_closure_gives_its_task_back_to_a_teammate(tmp_path):
    depots = [("2,0>1,0", 10.0), ("2,1>2,2", 40.0)]
    stuck, _, _ = run("hungarian-bfs", [RING_TASK], depots[:1], rows=RING, closures=[RING_CUT], horizon=600,
                      tmp_path=tmp_path, stall_s=60.0)
    assert stuck["tasks_done"] == 0 and stuck["stalls"] == 1  # alone: reported, nobody else to take it
    result, _, _ = run("hungarian-bfs", [RING_TASK], depots, rows=RING, closures=[RING_CUT], horizon=600,
                       tmp_path=tmp_path, stall_s=60.0, commit="dispatch")
    assert result["stalls"] >= 1 and result["tasks_done"] == 1
    assert result["tasks"].vehicle.tolist() == ["insp1"]


def test_an_idle_vehicle_parks_and_is_dispatched_when_a_task_frees_up(tmp_path):
    tasks = [Task("only", "1,1>1,2", 50.0, 30.0)]
    result, sim, ep = run("hungarian-bfs-replan", tasks, DEPOTS, tmp_path=tmp_path)
    assert result["tasks_done"] == 1
    assert ep.state.parked.sum() == 2  # both end parked: one never had a task, one after its service


def test_a_task_no_vehicle_can_reach_is_unreachable_and_ends_the_episode(tmp_path):
    rows = ["..#.", "..#.", "..#.", "..#."]  # column 3 cut off from columns 0-1
    tasks = [Task("cut", "0,3>1,3", 50.0, 5.0), Task("ok", "0,0>0,1", 50.0, 5.0)]
    result, sim, _ = run("hungarian-bfs-replan", tasks, [("2,0>2,1", 20.0)], rows=rows, tmp_path=tmp_path)
    assert list(result["tasks"].status) == ["unreachable", "done"]
    assert result["success"] and sim.time < 300


def test_pgmarl_yields_an_edge_a_teammate_is_heading_into(tmp_path):
    policy = hop_policy(tmp_path / "p.npz")
    tasks = [Task("a", "0,2>0,3", 50.0, 5.0), Task("b", "0,3>1,3", 50.0, 5.0)]
    result, sim, _ = run("pgmarl", tasks, [("0,0>0,1", 10.0), ("1,0>1,1", 10.0)], policy=policy,
                         tmp_path=tmp_path)
    assert result["tasks_done"] == 2 and result["conflicts"] == 0
    # without the rule, a table blind to its teammate bits drives into the teammate's edge
    result, sim, _ = run("pgmarl-learned-yield", tasks, [("0,0>0,1", 10.0), ("1,0>1,1", 10.0)], policy=policy,
                         tmp_path=tmp_path)
    assert result["tasks_done"] == 2 and result["conflicts"] > 0


def test_fleet_state_invariants_hold_under_random_operations():
    rng = np.random.default_rng(0)
    tasks = tuple(Task(f"t{k}", "e", 1.0, 1.0) for k in range(5))
    st = FleetState(("v0", "v1", "v2"), tasks, np.arange(5))
    st.arc[:] = rng.integers(0, 5, 3)
    for step in range(500):
        v = int(rng.integers(3))
        op = rng.integers(4)
        if op == 0 and st.target[v] < 0 and st.open_tasks().size:
            st.target[v] = int(rng.choice(st.open_tasks()))
            st.commit(v)
        elif op == 1:
            st.release(v)
        elif op == 2 and st.target[v] >= 0:
            st.arc[v] = st.task_arc[st.target[v]]
            st.finish(v, float(step))
        elif op == 3:
            st.arc[v] = int(rng.integers(5))
        assigned = np.flatnonzero(st.status == TaskStatus.ASSIGNED)
        assert all(st.target[st.task_vehicle[k]] == k and st.committed[st.task_vehicle[k]] for k in assigned)
        assert (np.isnan(st.done_at) == (st.status != TaskStatus.DONE)).all()
        assert (st.task_vehicle[st.status == TaskStatus.OPEN] == -1).all()


def test_a_policy_that_circles_is_broken_out_of_its_loop_whatever_its_length(tmp_path):
    from pgmarl_sumo.sumo.controllers import QController

    cycle = [(0, 0), (0, 1), (0, 2), (1, 2), (1, 1), (1, 0)]  # six edges round two blocks

    class Circling(QController):
        def wish(self, state_index, v, u, hop):
            r, c = map(int, self.topology.node_ids[u].split(","))
            if (r, c) not in cycle:
                return hop
            nr, nc = cycle[(cycle.index((r, c)) + 1) % len(cycle)]
            return {(-1, 0): 0, (1, 0): 1, (0, -1): 2, (0, 1): 3}[(nr - r, nc - c)]

    net = lattice_network(OPEN_4X4)
    job = Job(strategy="pgmarl", episode=0, seed=1, sumocfg="fake", tasks=(Task("t", "3,2>3,3", 50.0, 5.0),),
              depots=(("0,0>0,1", 10.0),), closures=(), static_closures=(), horizon_s=900,
              policy_file=hop_policy(tmp_path / "p.npz"), out_dir=str(tmp_path))
    sim = FakeSim(net)
    ep = ControlledEpisode(job, sim=sim, network=net)
    ep.controller = Circling(net, ep.router, ep.controller.policy, np.random.default_rng(0))
    result = ep.run()
    assert result["tasks_done"] == 1
    assert len(sim.entries) <= len(cycle) + 6  # one lap at most, then the potential to the task


def test_nobody_yields_to_a_parked_teammate(tmp_path):
    from pgmarl_sumo.sumo.routes import TurnRouter
    from pgmarl_sumo.sumo.strategies import make_controller

    net = lattice_network(OPEN_4X4)
    topo = net.topology
    task_arc = topo.arc_index("1,1>1,2")
    before = topo.arc_index("1,0>1,1")
    st = FleetState(("insp0", "insp1"), (Task("t", "1,1>1,2", 50.0, 5.0),), np.array([task_arc]))
    st.arc[:] = [before, topo.arc_index("0,1>1,1")]
    st.target[0] = 0
    st.parked[1] = True
    st.route_end[1] = task_arc  # parking appended the task edge to the teammate's route
    for name in ("pgmarl", "nexthop"):
        ctl = make_controller(name, net, TurnRouter(net), QPolicy(np.zeros((1, 144, 5)),
                              QConfig(state_kind="next-hop-sign", sensing="static+teammates")),
                              np.random.default_rng(0))
        assert ctl.step(st, 0, before) == task_arc
        st.parked[1] = False
        assert ctl.step(st, 0, before) != task_arc  # a moving teammate heading there is given way
        st.parked[1] = True


@pytest.mark.parametrize("strategy", ["hungarian-bfs-replan", "greedy", "pgmarl", "nexthop"])
@pytest.mark.parametrize("commit", ["late", "dispatch"])
def test_under_dispatch_commitment_nobody_is_reassigned(strategy, commit, tmp_path):
    policy = hop_policy(tmp_path / "p.npz") if strategy == "pgmarl" else None
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tuple(TASKS), depots=tuple(DEPOTS),
              closures=(), static_closures=(), horizon_s=900, policy_file=policy, out_dir=str(tmp_path),
              commit=commit)
    ep = ControlledEpisode(job, sim=FakeSim(net), network=net)
    first: dict[int, int] = {}
    assign = ep.assign

    def watch(v, k):
        if commit == "dispatch" and ep.state.target[v] >= 0:
            raise AssertionError(f"vehicle {v} re-assigned from {ep.state.target[v]} to {k}")
        first.setdefault(v, k)
        assign(v, k)

    ep.assign = watch
    result = ep.run()
    assert result["tasks_done"] == 3


def test_the_episode_clock_accounts_for_its_wall_time(tmp_path):
    shares = []
    for i in range(3):  # a fake episode lasts milliseconds: one descheduling shows, so the best of three
        result, _, _ = run("hungarian-bfs-replan", TASKS, DEPOTS, tmp_path=tmp_path / str(i))
        parts = result["setup_s"] + result["loop_s"] + result["compute_s"] + result["sumo_s"]
        assert parts <= result["wall_s"]  # nothing counted twice
        assert min(result["loop_s"], result["compute_s"], result["sumo_s"]) > 0
        shares.append(parts / result["wall_s"])
    # call overheads show at this size; real episodes are held to 5% in test_sumo_run
    assert max(shares) >= 0.8


def test_closures_that_hold_every_depot_give_unreachable_tasks_and_a_successful_run(tmp_path):
    closures = [Closure(edge, 0.0) for edge, _ in DEPOTS]
    result, _, _ = run("hungarian-bfs-replan", TASKS, DEPOTS, closures=closures, tmp_path=tmp_path)
    assert result["success"] and result["fleet_lost"] == len(DEPOTS)
    assert (result["tasks"].status == "unreachable").all()


def test_a_route_a_rerouter_changed_is_set_again_even_with_the_edges_the_runner_recorded(tmp_path):
    """A scenario's rerouter may change a fleet vehicle's route behind the runner's back: setting the
    edges the runner last recorded must still reach SUMO."""
    net = lattice_network(OPEN_4X4)
    job = Job(strategy="nexthop", episode=0, seed=1, sumocfg="fake", tasks=tuple(TASKS), depots=tuple(DEPOTS),
              closures=(), static_closures=(), horizon_s=900, out_dir=str(tmp_path))
    sim = FakeSim(net)
    ep = ControlledEpisode(job, sim=sim, network=net)
    steps = ep.steps()
    while not ep.dispatched:
        next(steps)
    v = next(i for i in range(ep.state.n) if len(ep.state.route_ahead(i)) >= 1)
    veh, recorded = sim.vehicles[ep.state.vehicles[v]], ep.state.routes[v][ep.state.route_pos[v]:]
    veh.route, veh.index = [veh.route[veh.index]], 0  # what a rerouter might leave: another route
    assert ep.set_route(v, recorded)
    assert veh.route == [net.topology.arc_ids[a] for a in recorded]
    steps.close()


def test_the_switching_margin_keeps_a_task_unless_another_saves_more():
    from pgmarl_sumo.sumo.routes import TurnRouter
    from pgmarl_sumo.sumo.strategies import make_controller

    net = lattice_network(OPEN_4X4)
    topo = net.topology
    tasks = (Task("far", "3,2>3,3", 50.0, 5.0), Task("near", "1,2>1,3", 50.0, 5.0))
    st = FleetState(("insp0",), tasks, np.array([topo.arc_index(t.edge) for t in tasks]))
    st.arc[0], st.target[0] = topo.arc_index("1,0>1,1"), 0  # holds the far task, not committed yet
    router = TurnRouter(net)
    far, near = router.cost_matrix(st.arc[:1], st.task_arc)[0]
    assert near < far
    ctl = make_controller("hungarian-bfs-replan", net, router, None, np.random.default_rng(0))
    even = 1 - near / far  # the margin at which both tasks cost the vehicle the same
    for margin, given in ((0.0, [(0, 1)]), (even - 0.01, [(0, 1)]), (even + 0.01, [])):
        ctl.switch_margin = margin
        assert list(ctl.assign(st, np.array([0]))) == given, margin  # [] : it keeps driving to its task
    st.parked[0] = True  # a parked vehicle is started again on the task it keeps
    assert list(ctl.assign(st, np.array([0]))) == [(0, 0)]


@pytest.mark.filterwarnings("error")  # inf - inf on an unreachable held task would warn (and be NaN)
def test_among_equally_good_assignments_the_dispatch_keeps_the_held_tasks():
    """Two vehicles on one edge cost the same to every task, so handing them their two tasks either way
    round costs the same: ``held`` keeps what they hold, the solver's pick swaps them, and a task that
    is better by more than the tolerance still wins."""
    from pgmarl_sumo.sumo.controllers import TIE_TOLERANCE
    from pgmarl_sumo.sumo.routes import TurnRouter
    from pgmarl_sumo.sumo.strategies import make_controller

    net = lattice_network(OPEN_4X4)
    topo = net.topology
    tasks = (Task("p", "3,2>3,3", 50.0, 5.0), Task("q", "0,2>0,3", 50.0, 5.0))
    st = FleetState(("insp0", "insp1"), tasks, np.array([topo.arc_index(t.edge) for t in tasks]))
    st.arc[:] = topo.arc_index("1,0>1,1")
    router = TurnRouter(net)
    ctl = make_controller("hungarian-bfs-replan", net, router, None, np.random.default_rng(0))
    ctl.ties = "solver"
    solver = dict(ctl.assign(st, np.array([0, 1])))  # nobody holds a task yet: the solver's pick
    st.target[:] = [solver[1], solver[0]]  # each holds the task the solver gives the other
    assert dict(ctl.assign(st, np.array([0, 1]))) == solver  # the solver swaps them back
    ctl.ties = "held"
    assert list(ctl.assign(st, np.array([0, 1]))) == []  # both keep driving to their tasks
    cost = router.cost_matrix(st.arc[:1], st.task_arc)[0]
    nearer = int(np.argmin(cost))
    st.target[:] = [1 - nearer, -1]  # vehicle 0 alone, holding the farther task
    assert cost[1 - nearer] - cost[nearer] >= 1.0 > TIE_TOLERANCE * (1 + cost.max())  # 1 m: no tie
    assert list(ctl.assign(st, np.array([0]))) == [(0, nearer)]
    topo.close([int(st.task_arc[1 - nearer])])  # the held task cut off: no longer reachable
    assert list(ctl.assign(st, np.array([0]))) == [(0, nearer)]
    topo.close([int(st.task_arc[nearer])])  # neither is: the vehicle drops its task
    assert list(ctl.assign(st, np.array([0]))) == [(0, -1)]


def test_every_episode_kind_gives_its_controller_the_truth_and_the_dispatch_rule(tmp_path):
    from pgmarl_sumo.sumo.config import RunConfig
    from pgmarl_sumo.sumo.env import _EnvEpisode

    net = lattice_network(OPEN_4X4)
    job = Job(strategy="nexthop", episode=0, seed=1, sumocfg="fake", tasks=tuple(TASKS), depots=tuple(DEPOTS),
              closures=(), static_closures=(), horizon_s=900, out_dir=str(tmp_path), switch_margin=0.3,
              closure_info="delayed:60", ties="solver")
    cfg = RunConfig()
    for ep in (ControlledEpisode(job, sim=FakeSim(net), network=net),
               _EnvEpisode(job, FakeSim(net), net, cfg, yielding=False)):
        assert ep.controller.truth is ep.closures.truth.topology
        assert ep.controller.truth is not ep.controller.topology  # delayed knowledge: two masks
        assert ep.controller.switch_margin == 0.3
        assert ep.controller.ties == "solver"


class _FleetVanishes(FakeSim):
    """A simulator that loses every fleet vehicle at ``at_s`` (as a mesoscopic run did: the fleet left,
    no task done)."""

    at_s = 5.0

    def _step(self):
        events = super()._step()
        if self.time < self.at_s:
            return events
        gone = tuple(v for v in self.vehicles if v.startswith("insp"))
        for v in gone:
            del self.vehicles[v]
            self.subscribed.discard(v)
        return StepEvents(departed=events.departed, arrived=events.arrived + gone,
                          stops_ended=events.stops_ended)


@pytest.mark.parametrize("strategy", ["hungarian-bfs-replan", "nexthop"])
def test_an_episode_that_loses_its_fleet_with_reachable_tasks_left_is_a_failure(strategy, tmp_path):
    """Judged from the surviving vehicles (the old rule), every open task of a lost fleet was
    'unreachable' and the episode a success with makespan 0."""
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tuple(TASKS), depots=tuple(DEPOTS),
              closures=(), static_closures=(), horizon_s=900, out_dir=str(tmp_path))
    result = ControlledEpisode(job, sim=_FleetVanishes(net), network=net).run()
    assert result["fleet_lost"] == len(DEPOTS) and result["tasks_done"] == 0
    assert not result["success"] and result["makespan_s"] == 900
    assert (result["tasks"].status == "timeout").all() and result["tasks_unreachable"] == 0


#: a vehicle heading east along row 1 to the task edge down from (1,3): one shortest way, along row 1
AHEAD_TASK = Task("down", "1,3>2,3", 50.0, 5.0)
AHEAD_DEPOT = ("1,0>1,1", 10.0)
#: the edge its route takes after the one it is on from about 10 s to 20 s
AHEAD_CUT = "1,2>1,3"


@pytest.mark.parametrize(("strategy", "info"), [
    ("nexthop", "global"), ("pgmarl", "global"), ("hungarian-bfs-replan", "delayed:200"),
    ("hungarian-bfs-replan", "local:200"), ("nexthop", "delayed:200"), ("greedy", "global")])
def test_a_vehicle_whose_chosen_next_edge_closes_decides_again_at_once(strategy, info, tmp_path):
    """The closure starts at 12 s while the vehicle is on the edge before it, its next edge chosen.
    Only route controllers re-decided on a closure, and only once the platform knew: an edge-by-edge
    vehicle stood at the closure until it stalled (the run's F1F2/F2F3 case), a re-planner until the
    news came. Now each drives on at the junction; where the platform's potential still points into
    the closure it does not know of (``nexthop`` under ``delayed``) or the strategy ignores it
    (``greedy``), the vehicle circles the block instead of standing."""
    policy = hop_policy(tmp_path / "p.npz") if strategy == "pgmarl" else None
    result, sim, ep = run(strategy, [AHEAD_TASK], [AHEAD_DEPOT], closures=[Closure(AHEAD_CUT, 12.0, 800.0)],
                          policy=policy, tmp_path=tmp_path, closure_info=info)
    entries = [(t, edge) for t, _, edge in sim.entries]
    on_before = next(t for t, edge in entries if edge == "1,1>1,2")
    assert on_before < 12.0 < on_before + 10.0  # on the edge before the cut when it starts
    assert min(t for t, _ in entries if t > on_before) <= on_before + 11.0  # drove on at the junction
    assert all(edge != AHEAD_CUT for t, edge in entries if t < 800.0)
    assert result["success"] and result["stalls"] == 0
    knows = info == "global" or strategy == "hungarian-bfs-replan"  # its potential, or its own eyes
    assert (result["makespan_s"] < 100.0) == (knows and strategy != "greedy")


@pytest.mark.parametrize("strategy", ["nexthop", "hungarian-bfs-replan"])
def test_under_local_knowledge_a_closure_that_starts_ahead_of_a_vehicle_is_reported_at_once(strategy,
                                                                                        tmp_path):
    """Reported only when a vehicle entered an edge ending at its junction, a closure that started while
    the vehicle was already on that edge was never reported."""
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=(AHEAD_TASK,),
              depots=(AHEAD_DEPOT,), closures=(Closure(AHEAD_CUT, 12.0, 800.0),), static_closures=(),
              horizon_s=900, out_dir=str(tmp_path), closure_info="local:3")
    ep = ControlledEpisode(job, sim=FakeSim(net), network=net)
    learned = []
    on_closure = ep.on_closure

    def logged():
        learned.append((ep.sim.time, bool(ep.topology.closed[net.topology.arc_index(AHEAD_CUT)])))
        on_closure()

    ep.on_closure = logged
    assert ep.run()["success"]
    assert learned[0] == (12.0 + 3.0, True)


@pytest.mark.parametrize("strategy", ["nexthop", "hungarian-bfs-replan"])
def test_a_vehicle_whose_task_edge_closes_ahead_drops_its_stop_drives_on_and_serves_it_later(strategy,
                                                                                         tmp_path):
    task = Task("next", AHEAD_CUT, 50.0, 5.0)
    result, sim, ep = run(strategy, [task], [AHEAD_DEPOT], closures=[Closure(AHEAD_CUT, 12.0, 100.0)],
                          tmp_path=tmp_path)
    assert result["success"] and result["command_errors"] == 0 and result["stalls"] == 0
    assert min(t for t, _, edge in sim.entries if edge == AHEAD_CUT) >= 100.0


def test_the_free_flow_bound_is_the_exact_time_of_one_task_and_no_strategy_beats_it(tmp_path):
    one = [Task("t", "0,2>0,3", 50.0, 10.0)]
    result, _, _ = run("hungarian-bfs-replan", one, [("0,0>0,1", 20.0)], tmp_path=tmp_path / "one")
    assert result["makespan_bound_s"] == pytest.approx((80.0 + 100.0 + 50.0) / 10.0 + 10.0)
    for strategy in ("hungarian-bfs-replan", "nexthop", "greedy"):
        result, _, _ = run(strategy, TASKS, DEPOTS, tmp_path=tmp_path / strategy)
        assert 0 < result["makespan_bound_s"] <= result["makespan_s"]
    closed = [Closure("1,3>2,3", 0.0)]  # task c cut off for the whole episode: not in the bound
    result, _, _ = run("nexthop", TASKS, DEPOTS, closures=closed, tmp_path=tmp_path / "cut")
    assert result["tasks_unreachable"] == 1 and 0 < result["makespan_bound_s"] <= result["makespan_s"]
