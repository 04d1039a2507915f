"""What the platform knows of closures (``--closure-info``) and the ``traveltime`` weight (fake simulator)."""

from __future__ import annotations

import numpy as np
import pytest
from fake_sim import FakeSim, lattice_network

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.grid.strategies import QPolicy
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.knowledge import ClosureInfo, ClosureKnowledge
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.state import FleetState
from pgmarl_sumo.sumo.strategies import make_controller
from pgmarl_sumo.sumo.tasks import Task
from pgmarl_sumo.sumo.traveltimes import PERIOD_S, SAMPLE_S, LiveTravelTimes

#: one shortest way from the depot to the task: north, then east along row 0 (walls in the middle)
RING = ["....", ".##.", "...."]
TASK = Task("far", "0,2>0,3", 50.0, 5.0)
CUT = Closure("0,1>0,2", 5.0)
DEPOT = ("2,0>1,0", 10.0)
#: the edge whose end junction is the one before the cut
BEFORE_CUT = "0,0>0,1"


def episode(closure_info: str, strategy: str = "hungarian-bfs-replan", tmp_path=None) -> ControlledEpisode:
    """A replan episode on the ring whose only shortest route is cut at 5 s; it logs, at every control
    step, (time, platform knows the cut, the cut holds) and the times the platform learned of a change."""
    net = lattice_network(RING)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=(TASK,), depots=(DEPOT,),
              closures=(CUT,), static_closures=(), horizon_s=600, out_dir=str(tmp_path),
              closure_info=closure_info)
    ep = ControlledEpisode(job, sim=FakeSim(net), network=net)
    cut = net.topology.arc_index(CUT.target)
    ep.log, ep.learned = [], []
    control, on_closure = ep.control, ep.on_closure

    def logged_control(t, entered, finished):
        ep.log.append((t, bool(ep.topology.closed[cut]), bool(ep.closures.truth.topology.closed[cut])))
        control(t, entered, finished)

    def logged_on_closure():
        ep.learned.append(ep.sim.time)
        on_closure()

    ep.control, ep.on_closure = logged_control, logged_on_closure
    return ep


@pytest.mark.parametrize(("text", "info"), [
    ("global", ClosureInfo()), ("delayed:60", ClosureInfo("delayed", 60.0)), ("local", ClosureInfo("local")),
    ("local:30", ClosureInfo("local", 30.0))])
def test_closure_info_settings_parse(text, info):
    assert ClosureInfo.parse(text) == info


@pytest.mark.parametrize("text", ["delayed:abc", "delayed", "global:5", "local:-1", "delayed:inf", "late"])
def test_bad_closure_info_is_refused(text):
    with pytest.raises(ValueError, match="global, delayed:SECONDS or local"):
        ClosureInfo.parse(text)


@pytest.mark.parametrize(("args", "needle"), [
    (["--closure-info", "delayed:abc"], "--closure-info: must be global, delayed:SECONDS or local"),
    (["--weight", "foo"], "--weight: invalid choice: 'foo'"),
])
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, args, needle):
    assert main(["run", *args, "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_under_global_knowledge_the_planner_replans_when_the_closure_starts(tmp_path):
    ep = episode("global", tmp_path=tmp_path)
    result = ep.run()
    assert ep.learned == [CUT.begin_s] and result["tasks_done"] == 1
    assert all(known == holds for _, known, holds in ep.log)


def test_under_delayed_knowledge_the_planner_reacts_only_after_the_delay(tmp_path):
    ep = episode("delayed:100", tmp_path=tmp_path)
    result = ep.run()
    assert ep.learned == [CUT.begin_s + 100]
    assert not any(known for t, known, _ in ep.log if t <= CUT.begin_s + 100)
    assert all(known for t, known, _ in ep.log if t > CUT.begin_s + 100)
    # it waited at the closure it did not know of, then drove round it
    assert result["tasks_done"] == 1 and result["makespan_s"] > CUT.begin_s + 100
    assert all(edge != CUT.target for _, _, edge in ep.sim.entries)


def test_under_local_knowledge_a_closure_is_known_once_a_fleet_vehicle_reaches_its_junction(tmp_path):
    ep = episode("local", tmp_path=tmp_path)
    result = ep.run()
    reached = min(t for t, _, edge in ep.sim.entries if edge == BEFORE_CUT)
    assert reached > CUT.begin_s + 5  # the closure held a while before anyone came near it
    assert ep.learned == [reached]
    assert not any(known for t, known, _ in ep.log if t <= reached)
    assert any(holds for t, _, holds in ep.log if t <= reached)
    assert result["tasks_done"] == 1 and all(edge != CUT.target for _, _, edge in ep.sim.entries)


def test_local_knowledge_with_a_delay_broadcasts_the_sighting_later(tmp_path):
    ep = episode("local:40", tmp_path=tmp_path)
    ep.run()
    reached = min(t for t, _, edge in ep.sim.entries if edge == BEFORE_CUT)
    assert ep.learned == [reached + 40]


def test_a_vehicle_sees_its_own_junctions_closed_exit_the_platform_does_not_know_of():
    net = lattice_network(["....", "....", "....", "...."])
    topo = net.topology
    before, closed = topo.arc_index("1,0>1,1"), topo.arc_index("1,1>1,2")
    task_arc = topo.arc_index("1,2>1,3")
    st = FleetState(("insp0",), (Task("t", "1,2>1,3", 50.0, 5.0),), np.array([task_arc]))
    st.arc[0], st.target[0] = before, 0
    truth = ClosureKnowledge(ClosureInfo("local"), net).truth.topology
    truth.close([closed])
    assert not topo.closed[closed]
    policy = QPolicy(np.zeros((1, 144, 5)), QConfig(state_kind="next-hop-sign", sensing="static+teammates"))
    for name in ("nexthop", "pgmarl", "greedy"):
        ctl = make_controller(name, net, TurnRouter(net), policy, np.random.default_rng(0))
        assert ctl.step(st, 0, before) == closed  # the platform's knowledge alone: straight on
        ctl.truth = truth
        assert ctl.step(st, 0, before) != closed  # the vehicle at the junction sees the closure
        assert ctl.fallback(st, 0, before) != closed


def test_the_traveltime_weight_routes_round_a_slow_edge():
    net = lattice_network(["....", "....", "....", "...."])
    topo = net.topology
    slow = topo.arc_index("0,1>0,2")
    source, target = topo.arc_index("0,0>0,1"), topo.arc_index("0,2>0,3")
    router = TurnRouter(net, "traveltime")
    assert slow in router.route(source, target)
    speeds = {topo.arc_ids[slow]: 0.5}  # a jam: 0.5 m/s where the limit is 10
    router.set_step_cost(topo.arc_length / np.array([speeds.get(e, 10.0) for e in topo.arc_ids]))
    assert slow not in router.route(source, target)
    assert TurnRouter(net, "length").route(source, target) == [source, slow, target]


def test_live_travel_times_feed_the_router_the_mean_of_each_periods_samples():
    net = lattice_network(["...", "..."])
    sim = FakeSim(net)
    router = TurnRouter(net, "traveltime")
    live = LiveTravelTimes(sim, router)
    edge = net.topology.arc_ids[0]
    live.on_step(0.0)
    assert router.step_cost[0] == pytest.approx(100.0 / 10.0)  # free flow at the start
    speeds = {SAMPLE_S: 5.0, 2 * SAMPLE_S: 2.0}
    t = SAMPLE_S
    while t <= PERIOD_S:
        sim.edge_speed[edge] = speeds.get(t, 10.0)
        live.on_step(t)
        if t < PERIOD_S:
            assert router.step_cost[0] == pytest.approx(10.0)  # set once a period only
        t += 1.0
    samples = [100.0 / speeds.get(k * SAMPLE_S, 10.0) for k in range(1, int(PERIOD_S / SAMPLE_S) + 1)]
    assert live.updates == 2 and router.step_cost[0] == pytest.approx(np.mean(samples))


def test_a_traveltime_episode_drives_round_a_jammed_edge(tmp_path):
    net = lattice_network(["....", "....", "....", "...."])
    jam = "0,1>0,2"
    job = Job(strategy="hungarian-bfs-replan", episode=0, seed=1, sumocfg="fake",
              tasks=(Task("t", "0,2>0,3", 50.0, 5.0),), depots=(("0,0>0,1", 20.0),), closures=(),
              static_closures=(), horizon_s=600, out_dir=str(tmp_path), weight="traveltime")
    sim = FakeSim(net)
    sim.edge_speed[jam] = 0.5
    result = ControlledEpisode(job, sim=sim, network=net).run()
    assert result["tasks_done"] == 1 and all(edge != jam for _, _, edge in sim.entries)
