import json

import numpy as np
import pytest

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.policy_file import load_policy, save_policy
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.grid.strategies import QPolicy


def test_roundtrip_keeps_tables_and_config(tmp_path):
    q = np.random.default_rng(0).normal(size=(3, 144, 5))
    cfg = QConfig(episodes=10, state_kind="next-hop-sign", sensing="static+teammates")
    save_policy(tmp_path / "p.npz", QPolicy(q, cfg), RewardConfig(shaping="ng"), "grid")
    policy, meta = load_policy(tmp_path / "p.npz")
    np.testing.assert_array_equal(policy.q, q)
    assert policy.cfg == cfg and meta["rewards"]["shaping"] == "ng"


def test_refuses_wrong_version_shape_and_pickles(tmp_path):
    meta = {"format_version": 99, "q": {}, "rewards": {}}
    np.savez(tmp_path / "v.npz", q=np.zeros((1, 144, 5)), meta=np.array(json.dumps(meta)))
    with pytest.raises(InputError, match="format_version"):
        load_policy(tmp_path / "v.npz")
    meta = {"format_version": 1, "q": {"episodes": 3}, "rewards": {}}
    np.savez(tmp_path / "s.npz", q=np.zeros((1, 10, 5)), meta=np.array(json.dumps(meta)))
    with pytest.raises(InputError, match="shape"):
        load_policy(tmp_path / "s.npz")
    np.savez(tmp_path / "o.npz", q=np.zeros((1, 144, 5)), meta=np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match="not a pgmarl-sumo policy"):
        load_policy(tmp_path / "o.npz")
    with pytest.raises(InputError, match="not found"):
        load_policy(tmp_path / "missing.npz")


def test_a_policy_file_named_without_npz_holds_the_policy(tmp_path):
    """np.savez appends .npz to a name without it: the table went to a stray file, the name stayed empty."""
    save_policy(tmp_path / "policy", QPolicy(np.ones((2, 144, 5)), QConfig()), RewardConfig(), "grid")
    assert [p.name for p in tmp_path.iterdir()] == ["policy"]
    np.testing.assert_array_equal(load_policy(tmp_path / "policy")[0].q, np.ones((2, 144, 5)))
