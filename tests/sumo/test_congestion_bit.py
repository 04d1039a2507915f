"""examples/congestion_bit.py: the state bit marks a congested next-hop exit, and the table learns on it."""

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.core.observation import N_STATES, sign_actions, state_index
from pgmarl_sumo.sumo.config import SUMO_TRAINING, RunConfig
from pgmarl_sumo.sumo.env import SumoFleetEnv
from pgmarl_sumo.sumo_nets import scenario_path

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "congestion_bit.py"
spec = importlib.util.spec_from_file_location("congestion_bit", SCRIPT)
congestion_bit = importlib.util.module_from_spec(spec)
spec.loader.exec_module(congestion_bit)


def _obs(signs: tuple[int, int], congested: tuple[int, int, int, int]) -> np.ndarray:
    o = np.zeros(15, dtype=np.int64)
    o[0] = state_index(np.array([signs]), np.array([0]))[0]
    o[11:15] = congested
    return o


@pytest.mark.parametrize("signs", [(0, 1), (0, -1), (-1, 0), (1, 0)])
def test_the_bit_is_set_by_the_hop_exit_alone(signs):
    hop = int(sign_actions()[_obs(signs, (0, 0, 0, 0))[0]])
    only_hop = tuple(int(i == hop) for i in range(4))
    all_but_hop = tuple(1 - b for b in only_hop)
    out = congestion_bit.CongestionBit.with_bit({"a": _obs(signs, only_hop), "b": _obs(signs, all_but_hop)})
    assert out["a"][0] == _obs(signs, only_hop)[0] + N_STATES
    assert out["b"][0] == _obs(signs, all_but_hop)[0]
    np.testing.assert_array_equal(out["a"][1:], _obs(signs, only_hop)[1:])  # the rest as observed


def test_no_hop_no_bit():
    o = _obs((0, 0), (1, 1, 1, 1))  # no target: signs 0, the hop is stay
    assert congestion_bit.CongestionBit.with_bit({"a": o})["a"][0] == o[0]


@pytest.mark.slow
def test_the_table_learns_in_congested_states_and_the_script_pairs_three_arms(tmp_path, capsys, monkeypatch):
    cfg = RunConfig(scenario=scenario_path("irregular"), fleet=3, tasks=4, horizon_s=600.0, demand=3.0,
                    q=replace(SUMO_TRAINING, episodes=3))
    env = congestion_bit.CongestionBit(SumoFleetEnv(cfg))
    try:
        q = congestion_bit.train(env, cfg, 2 * N_STATES)
    finally:
        env.close()
    assert (q[:, :N_STATES] != 0).any() and (q[:, N_STATES:] != 0).any()

    out = tmp_path / "bit.csv"
    monkeypatch.setattr("sys.argv", ["congestion_bit.py", "district10", "--seeds", "0,1", "--episodes", "1",
                                     "--tests", "2", "--horizon", "400", "--out", str(out)])
    congestion_bit.main()
    e = pd.read_csv(out)
    assert sorted(e.strategy.unique()) == ["base", "bit", "nexthop"]
    assert len(e) == 3 * 2 * 2 and e.groupby("strategy").pair.nunique().eq(4).all()
    assert "makespan ÷ nexthop" in capsys.readouterr().out
