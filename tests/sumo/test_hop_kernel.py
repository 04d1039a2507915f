"""The compiled edge-by-edge decision gives the Python path's decisions, draw for draw."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from fake_sim import lattice_network

from pgmarl_sumo.core.observation import N_STATES
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.grid.strategies import QPolicy
from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.controllers import QController
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.state import FleetState
from pgmarl_sumo.sumo.strategies import make_controller
from pgmarl_sumo.sumo.tasks import Task
from pgmarl_sumo.sumo_nets import scenario_path

NETWORKS = {"lattice": lambda: lattice_network(["....", ".#..", "....", "...."]),
            "irregular": lambda: load_network(scenario_path("irregular"))}


def both_paths(net, name: str, state_kind: str, sensing: str, seed: int) -> dict[bool, QController]:
    """The compiled and the Python controller of strategy ``name``, on one table with many ties."""
    q = np.random.default_rng(seed).integers(0, 3, (2, N_STATES, 5)).astype(float)
    policy = QPolicy(q, QConfig(state_kind=state_kind, sensing=sensing))
    out = {}
    for compiled in (True, False):
        ctl = make_controller(name, net, TurnRouter(net), policy, np.random.default_rng(seed))
        ctl.compiled = ctl.compiled and compiled
        out[compiled] = ctl
    return out


@pytest.mark.parametrize("network", sorted(NETWORKS))
@pytest.mark.parametrize("name", ["pgmarl", "pgmarl-learned-yield", "nexthop"])
@pytest.mark.parametrize("state_kind,sensing",
                         [("next-hop-sign", "static+teammates"), ("target-sign", "static")])
def test_the_compiled_decision_is_the_python_decision(network, name, state_kind, sensing):
    rng = np.random.default_rng(3)
    net = NETWORKS[network]()
    topo = net.topology
    truth = copy.deepcopy(topo)
    paths = both_paths(net, name, state_kind, sensing, seed=5)
    assert paths[True].compiled and not paths[False].compiled
    for ctl in paths.values():
        ctl.truth = truth
    n, m = 8, topo.n_arcs
    tasks = tuple(Task(f"t{k}", "e", 1.0, 1.0) for k in range(6))
    st = FleetState(tuple(f"insp{i}" for i in range(n)), tasks, rng.choice(m, 6, replace=False))
    kinds = set()
    for rnd in range(80):
        if rnd % 10 == 0:  # the platform's closures and the truth differ
            topo.set_closed(rng.random(m) < 0.15)
            truth.set_closed(rng.random(m) < 0.15)
        st.arc[:] = np.where(rng.random(n) < 0.1, -1, rng.integers(0, m, n))
        st.route_end[:] = np.where(rng.random(n) < 0.2, -1, rng.integers(0, m, n))
        st.parked[:] = rng.random(n) < 0.3
        moved_on = rng.random(n) < 0.3  # some targets change (a new leg: the loop memory starts again)
        st.target[moved_on] = rng.integers(0, 6, moved_on.sum())
        for v in np.flatnonzero((st.target >= 0) & (st.arc >= 0)).tolist():
            compiled, python = list(paths[True].decide(st, v)), list(paths[False].decide(st, v))
            assert compiled == python
            kinds.add((type(python[0]).__name__, bool(getattr(python[0], "detour", ()))))
    assert {("Hop", False), ("Hop", True), ("Park", False)} <= kinds  # every kind of decision was compared
    fast = paths[True]
    if fast.uses_table:  # both took the same draws: the next unused one is the generator's next
        assert fast._draws[fast._cursor[0]] == paths[False].rng.random()


def test_a_subclass_that_overrides_a_repeated_method_decides_in_python():
    net = NETWORKS["lattice"]()

    class Circling(QController):
        def wish(self, state_index, v, u, hop):
            return 0

    policy = QPolicy(np.zeros((1, N_STATES, 5)), QConfig())
    assert make_controller("pgmarl", net, TurnRouter(net), policy, np.random.default_rng(0)).compiled
    assert not Circling(net, TurnRouter(net), policy, np.random.default_rng(0)).compiled
