"""``vrp-value-sN``: V(junction, time bin) learned by TD(0) from training episodes, and ``vrp`` whose idle
vehicles wait at its peaks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fake_sim import FakeSim, lattice_network
from test_informed_rows import OPEN_4X4, STREAM, drive, episode

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.sumo import value
from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, prepare, request_history
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.tasks import Task, usable_arcs
from pgmarl_sumo.sumo_nets import scenario_path

CORNER = ["2,3>3,3", "3,3>3,2"]  # edges at the south-east corner of the 4 × 4 lattice


def corner_history(episodes=5, release_s=0.0):
    return tuple(Task(f"t{i}", edge, 50.0, 10.0, release_s=release_s)
                 for _ in range(episodes) for i, edge in enumerate(CORNER))


def learned(history, n_bins=3, **td):
    net = lattice_network(OPEN_4X4)
    topo, arcs = net.topology, usable_arcs(net)
    eps = value.split_episodes(history)
    r = [value.rewards(value.free_flow_times(topo, arcs, net.speed_limit, e),
                       np.array([t.release_s for t in e]), n_bins) for e in eps]
    return topo, value.td_value(r, np.random.default_rng(0), **td)


def test_the_history_splits_into_its_episodes():
    assert [len(e) for e in value.split_episodes(corner_history(4))] == [2, 2, 2, 2]
    from_a_file = tuple(Task(name, edge, 50.0, 10.0) for _ in range(3)
                        for name, edge in zip("ab", CORNER, strict=True))
    assert [len(e) for e in value.split_episodes(from_a_file)] == [2, 2, 2]  # ids that never say t0


def test_free_flow_time_from_a_tasks_source_junction_is_along_its_edge():
    net = lattice_network(OPEN_4X4)
    topo = net.topology
    task = Task("t0", CORNER[0], 50.0, 10.0)
    times = value.free_flow_times(topo, usable_arcs(net), net.speed_limit, (task,))
    src = topo.arc_src[topo.arc_index(task.edge)]
    assert times[src, 0] == pytest.approx(5.0)  # 50 m at 10 m/s
    assert (times[:, 0] >= 5.0 - 1e-9).all()


def test_after_training_the_hot_spot_is_worth_more_than_the_far_corner():
    topo, v = learned(corner_history())
    hot = topo.node_index("3,3")
    far = topo.node_index("0,0")
    assert v[hot, 0] > 2 * v[far, 0] > 0


def test_td_converges_to_the_discounted_return_and_gamma_carries_later_bins():
    """Every request in bin 1: V(·, 0) is γ·r(·, 1) and only a working discount puts it there."""
    history = corner_history(release_s=value.BIN_S + 1.0)
    topo, v = learned(history, alpha=0.5, sweeps=200)
    net = lattice_network(OPEN_4X4)
    r = value.rewards(value.free_flow_times(topo, usable_arcs(net), net.speed_limit, history[:2]),
                      np.array([value.BIN_S + 1.0] * 2), 3)
    assert np.allclose(v[:, 1], r[:, 1]) and np.allclose(v[:, 2], 0.0)
    assert np.allclose(v[:, 0], value.GAMMA * r[:, 1])
    _, myopic = learned(history, alpha=0.5, sweeps=200, gamma=0.0)
    assert np.allclose(myopic[:, 0], 0.0)


def test_a_td_step_changes_the_value_and_no_step_leaves_it_zero():
    _, none = learned(corner_history(), sweeps=0)
    _, one = learned(corner_history(1), sweeps=1)
    assert not none.any() and one.any()


def test_idle_vehicles_wait_at_the_learned_peak_and_serve_its_requests_sooner(tmp_path):
    tasks = (STREAM[0], STREAM[2])
    topo = lattice_network(OPEN_4X4).topology
    corner = {topo.node_index(n) for n in ("2,3", "3,3", "3,2")}  # the ends of the corner's edges

    def at_peak(ep, t):
        if t == 100.0:
            posts = ep.controller.posts_by_bin[0].tolist()
            assert posts[0] in corner  # the best post: at the corner
            assert any(ep.topology.arc_dst[s] == posts[0] for s in ep.stations if s >= 0)

    learner = drive(episode("vrp-value-s0", tmp_path / "v", tasks, corner_history()), at_peak)
    vrp = drive(episode("vrp", tmp_path / "vrp", tasks))
    assert learner["success"] and learner["completion_mean_s"] < vrp["completion_mean_s"]
    blind = drive(episode("vrp-value-s0", tmp_path / "none", tasks))  # no history: vrp's waits
    assert blind["tasks"].done_at_s.tolist() == vrp["tasks"].done_at_s.tolist()


def test_posts_are_the_best_values_kept_apart():
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [500.0, 0.0], [900.0, 0.0]])
    v = np.array([3.0, 2.9, 1.0, 2.0])
    assert value.peaks(v, xy, np.arange(4), 2, radius_m=300.0).tolist() == [0, 3]
    assert value.peaks(v, xy, np.arange(4), 5, radius_m=300.0).tolist() == [0, 3, 2]
    assert value.peaks(v, xy, np.arange(4), 2, radius_m=50.0).tolist() == [0, 1]


def test_each_training_seed_learns_from_its_own_training_episodes(tmp_path):
    cfg = RunConfig(scenario=scenario_path("district10"), seed=1, episodes=2, tasks=4, arrivals="poisson:30",
                    hotspots="2", strategies=("vrp-centroids", *(f"vrp-value-s{s}" for s in (0, 1, 2))))
    prepared = prepare(cfg)
    jobs, _ = episode_jobs(prepared, tmp_path, {})
    by = {j.strategy: j.history for j in jobs}
    assert by["vrp-value-s1"] == by["vrp-centroids"] == request_history(prepared)  # run seed 1
    assert by["vrp-value-s0"] == request_history(prepared, 0) != by["vrp-value-s2"]
    tested = {(t.edge, t.pos, t.release_s) for _, ts, _ in prepared.plans for t in ts}
    for s in ("vrp-value-s0", "vrp-value-s1", "vrp-value-s2"):
        assert not tested & {(t.edge, t.pos, t.release_s) for t in by[s]}


#: a request between the fleet's places, then one at the corner the history says requests come from
BETWEEN_THEN_CORNER = (Task("a", "1,2>1,3", 50.0, 10.0, release_s=100.0),
                       Task("b", CORNER[0], 50.0, 10.0, release_s=140.0))


def test_the_value_weight_reaches_the_plan_and_keeps_the_vehicle_at_the_peak_there(tmp_path):
    """Weight 0 is ``vrp-value`` to the second; a heavy weight sends the vehicle off the peak to both
    requests, so the one at the peak serves none."""
    def run(strategy, **options):
        ep = episode(strategy, tmp_path / f"{strategy}{options}", BETWEEN_THEN_CORNER, corner_history(),
                     **options)
        return drive(ep)["tasks"]

    posts = run("vrp-value-s0")
    unweighted = run("vrp-value-weighted-s0", value_weight_s=0.0)
    assert unweighted.done_at_s.tolist() == posts.done_at_s.tolist()
    assert unweighted.vehicle.tolist() == ["insp0", "insp1"]  # the nearest vehicle serves each
    heavy = run("vrp-value-weighted-s0", value_weight_s=1000.0)
    assert heavy.vehicle.tolist() == ["insp0", "insp0"]


def test_the_terminal_cost_is_the_value_given_up_times_the_weight(tmp_path):
    ep = episode("vrp-value-weighted-s0", tmp_path, BETWEEN_THEN_CORNER, corner_history(), value_weight_s=2.0)
    c, topo = ep.controller, ep.topology
    c.prepare(ep.state)
    arcs = np.array([topo.arc_index(CORNER[0]), topo.arc_index("0,0>0,1"), topo.arc_index("1,0>1,1")])
    v = c.value[:, 0]
    expected = 2.0 * c.cost_per_s * (v.max() - v[topo.arc_dst[arcs]])
    assert np.allclose(c.terminal(ep.state, arcs), expected)
    assert c.terminal(ep.state, arcs)[0] == pytest.approx(0.0) and (expected[1:] > 0).all()


def test_idle_vehicles_climb_the_value_to_distinct_local_peaks(tmp_path):
    """Both vehicles idle until the first release: each climbs from where it is, the first to the top
    of V at the corner, the second to the best junction it can reach without the first's."""
    placed = []

    def first_places(ep, t):
        if ep.controller.posts and not placed:
            placed.append({v: int(ep.topology.arc_dst[a]) for v, a in ep.controller.posts.items()})

    ep = episode("vrp-potential-s0", tmp_path, BETWEEN_THEN_CORNER, corner_history())
    result = drive(ep, first_places)
    topo, v = ep.topology, ep.controller.value[:, 0]
    (places,) = placed
    assert len(set(places.values())) == 2
    top = max(places.values(), key=v.__getitem__)
    assert top in {topo.node_index(n) for n in ("2,3", "3,3", "3,2")} and v[top] == pytest.approx(v.max())
    for u in places.values():  # no out-neighbour but the other's place is worth more
        others = set(places.values()) - {u}
        out = [int(topo.arc_dst[a]) for a in ep.controller.out_arcs[u].tolist()]
        assert all(v[w] <= v[u] for w in out if w not in others)
    assert result["success"]


def test_the_weighted_rows_refuse_the_makespan_objective():
    from pgmarl_sumo.core.validation import ConfigError

    for row in ("vrp-value-weighted-s0", "vrp-potential-s1"):
        with pytest.raises(ConfigError, match="objective.*completion"):
            RunConfig(scenario=scenario_path("district10"), strategies=(row,), objective="makespan")


@pytest.mark.parametrize("strategy", ["vrp-centroids", "vrp-value-s0", "vrp-potential-s0"])
def test_posts_are_learned_on_the_network_as_the_episode_starts(strategy, tmp_path):
    """The corner's edges closed for the whole episode (a scenario's permanent closures): no post,
    wait arc or climbing step of a row that posts its vehicles lies on one of them."""
    ep = episode(strategy, tmp_path, BETWEEN_THEN_CORNER[:1], corner_history())
    job = replace(ep.job, static_closures=tuple(Closure(e) for e in ("2,3>3,3", "3,3>3,2", "3,2>3,3",
                                                                     "3,3>2,3")))
    net = lattice_network(OPEN_4X4)
    ep = ControlledEpisode(job, sim=FakeSim(net), network=net)
    steps = ep.steps()
    next(steps)
    c, closed = ep.controller, set(np.flatnonzero(ep.topology.closed).tolist())
    assert closed
    if strategy == "vrp-centroids":
        assert not set(c.centre_arcs.tolist()) & closed
    else:
        assert not set(c.wait_arc[c.wait_arc >= 0].tolist()) & closed
        assert not set(c.wait_arc[np.concatenate(c.posts_by_bin)].tolist()) & closed
    if strategy == "vrp-potential-s0":
        assert not set(np.concatenate(c.out_arcs).tolist()) & closed
    steps.close()
