"""Works at recurring sites: the sites chosen from the network, the closures drawn per episode."""

from __future__ import annotations

import numpy as np
import pytest
from fake_sim import lattice_network
from scipy.sparse.csgraph import floyd_warshall

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, prepare
from pgmarl_sumo.sumo.worksites import Worksites, site_impacts, streets
from pgmarl_sumo.sumo_nets import scenario_path

#: a 3×3 block whose south-west corner is a dead end: its one street is a bridge
SPUR = ["...", "...", ".##"]


@pytest.mark.parametrize("text", ["0:0.5:10-20", "2:1.5:10-20", "2:0.5:20-10", "2:0.5", "x", "2:0.5:-5-10"])
def test_bad_worksite_settings_are_refused(text):
    with pytest.raises(ValueError, match="K:P:START-END"):
        Worksites.parse(text)


def test_worksite_settings_parse():
    assert Worksites.parse("none") is None
    assert Worksites.parse("5:0.5:300-1500") == Worksites(5, 0.5, 300.0, 1500.0)


def test_a_sites_impact_is_what_its_closure_adds_to_all_shortest_paths_and_bridges_are_never_sites():
    net = lattice_network(SPUR)
    topo = net.topology
    impacts = site_impacts(net)
    spur = topo.node_index("2,0")
    bridge = [s for s in streets(net) if spur in topo.arc_src[list(s)]]
    assert len(bridge) == 1 and bridge[0] not in impacts
    assert len(impacts) == len(streets(net)) - 1

    def total(kept):
        dense = np.full((topo.n_nodes, topo.n_nodes), np.inf)
        dense[topo.arc_src[kept], topo.arc_dst[kept]] = topo.arc_length[kept]
        return floyd_warshall(dense).sum()

    arcs = np.arange(topo.n_arcs)
    for street, impact in impacts.items():
        assert impact == pytest.approx(total(arcs[~np.isin(arcs, street)]) - total(arcs))
    sites = Worksites(2, 0.5, 10.0, 20.0).sites(net)
    best = sorted(impacts.values())[-2:]
    assert sorted(impacts[tuple(sorted(topo.arc_index(e) for e in s))] for s in sites) == best


def test_each_site_closes_whole_with_its_probability_the_same_for_a_seed_and_episode():
    works = Worksites(3, 0.3, 100.0, 400.0)
    sites = [("a>b", "b>a"), ("c>d", "d>c"), ("e>f",)]
    draws = [works.draw(sites, 7, e, 50.0) for e in range(600)]
    assert draws[4] == works.draw(sites, 7, 4, 50.0) and draws != [works.draw(sites, 8, e, 50.0)
                                                                    for e in range(600)]
    for closures in draws:
        shut = {c.target for c in closures}
        assert all(set(s) <= shut or not set(s) & shut for s in sites)
        assert all((c.begin_s, c.end_s) == (150.0, 450.0) for c in closures)
    rate = np.mean([[s[0] in {c.target for c in d} for s in sites] for d in draws])
    assert 0.25 < rate < 0.35


def test_every_strategy_of_an_episode_meets_the_same_works(tmp_path):
    cfg = RunConfig(scenario=scenario_path("irregular"), episodes=6, worksites="4:0.5:300-900",
                    closures=(), strategies=("hungarian-bfs-replan", "nexthop"))
    jobs, _ = episode_jobs(prepare(cfg), tmp_path, {})
    by_episode = {}
    for job in jobs:
        by_episode.setdefault(job.episode, set()).add(job.closures)
    assert all(len(c) == 1 for c in by_episode.values())
    assert len({next(iter(c)) for c in by_episode.values()}) > 1  # the episodes differ
    with pytest.raises(InputError, match="worksites"):
        RunConfig(worksites="4:2:300-900")
