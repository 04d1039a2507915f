"""Potentials: incremental recompute equals a full one; closures change and restore fields."""

from __future__ import annotations

import numpy as np
import pytest

from pgmarl_sumo import sumo_nets
from pgmarl_sumo.core.potentials import Potentials
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap
from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.rerouters import sumocfg_closures


def _topology(kind: str):
    if kind == "grid":
        return GridMap(PAPER_MAP).topology
    return load_network(sumo_nets.scenario_path(kind)).topology


@pytest.mark.parametrize("kind", ["grid", "district10", "irregular"])
@pytest.mark.parametrize("weight", ["hops", "length"])
def test_incremental_equals_full_recompute(kind, weight):
    topo = _topology(kind)
    rng = np.random.default_rng(11)
    targets = rng.choice(topo.n_nodes, size=6, replace=False)
    pot = Potentials(topo, targets, weight=weight)
    steps = 40
    for _ in range(steps):
        arcs = rng.choice(topo.n_arcs, size=int(rng.integers(1, 4)), replace=False)
        if rng.random() < 0.6:
            topo.close(arcs)
        else:
            topo.reopen(np.flatnonzero(topo.closed)[: int(rng.integers(1, 5))])
        full = Potentials(topo, targets, weight=weight).field
        np.testing.assert_array_equal(pot.field, full)
    assert 0 < pot.recomputed_rows < steps * targets.size


def test_several_changes_between_reads():
    topo = _topology("district10")
    rng = np.random.default_rng(5)
    targets = rng.choice(topo.n_nodes, size=4, replace=False)
    pot = Potentials(topo, targets, weight="length")
    for _ in range(10):
        topo.close(rng.choice(topo.n_arcs, size=3, replace=False))
        topo.reopen(rng.choice(np.flatnonzero(topo.closed), size=2, replace=False))
        topo.close(rng.choice(topo.n_arcs, size=2, replace=False))
        np.testing.assert_array_equal(pot.field, Potentials(topo, targets, weight="length").field)


def test_unrelated_closure_recomputes_nothing():
    topo = _topology("district10")
    pot = Potentials(topo, np.array([topo.node_index("A0")]))
    before = pot.field.copy()
    topo.close([topo.arc_index("A0A1")])  # leaves A0, never on a path *to* A0
    np.testing.assert_array_equal(pot.field, before)
    assert pot.recomputed_rows == 0


def test_close_then_reopen_changes_then_restores():
    topo = _topology("district10")
    target = topo.node_index("F4")
    pot = Potentials(topo, np.array([target]), weight="length")
    before = pot.field.copy()
    arc = topo.arc_index("E4F4")
    e4 = topo.node_index("E4")
    assert before[0, e4] == pytest.approx(topo.arc_length[arc])
    topo.close([arc])
    assert pot.field[0, e4] > before[0, e4]
    assert pot.recomputed_rows == 1
    topo.reopen([arc])
    np.testing.assert_array_equal(pot.field, before)
    assert pot.recomputed_rows == 2


def test_cut_off_task_is_unreachable_not_an_error():
    topo = _topology("district10")
    sumocfg_closures(sumo_nets.scenario_path("district10")).apply(topo, 0.0)
    wall = topo.node_index("C7")  # a wall junction: every edge closed
    e5 = topo.node_index("E5")
    pot = Potentials(topo, np.array([wall, e5]), weight="hops")
    assert np.isinf(pot.field[0]).sum() == topo.n_nodes - 1 and pot.field[0, wall] == 0
    into_e5 = np.flatnonzero(topo.arc_dst == e5)
    topo.close(into_e5)
    assert np.isinf(pot.field[1, np.arange(topo.n_nodes) != e5]).all()
    topo.reopen(into_e5)
    assert np.isfinite(pot.field[1, topo.node_index("A0")])
