"""The headroom gate: against the toughest fair row, by the whole interval, failures counted."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pgmarl_sumo.analysis.gates import against_toughest, headroom_gate


def frame(rows: dict[str, np.ndarray], failed: dict[str, list[int]] | None = None) -> pd.DataFrame:
    out = []
    for name, values in rows.items():
        for e, v in enumerate(values):
            out.append({"strategy": name, "episode": e, "metric": float(v),
                        "success": e not in (failed or {}).get(name, [])})
    return pd.DataFrame(out)


BASE = np.random.default_rng(0).uniform(100, 200, 20)


def test_the_gap_is_taken_against_the_toughest_fair_row():
    df = frame({"ref": BASE, "better": BASE * 0.9, "oracle": BASE * 0.8})
    g = headroom_gate(df, "metric", "oracle", ["ref", "better"], "ref")
    assert g.toughest == "better" and np.isclose(g.ratio, 0.8 / 0.9) and np.isclose(g.gap, 1 - 0.8 / 0.9)
    assert g.passes and g.n == 20


def test_a_gate_passes_only_when_the_whole_interval_clears_it():
    noisy = BASE * np.where(np.arange(20) % 2, 0.80, 1.05)  # a mean gap above 8%, an interval across it
    g = headroom_gate(frame({"ref": BASE, "oracle": noisy}), "metric", "oracle", ["ref"], "ref")
    assert g.gap > 0.08 and g.high > 0.92 and not g.passes


def test_an_oracle_that_fails_more_episodes_never_passes():
    df = frame({"ref": BASE, "oracle": BASE * 0.5}, failed={"oracle": [3]})
    g = headroom_gate(df, "metric", "oracle", ["ref"], "ref")
    assert g.high < 0.92 and g.oracle_failed == 1 and not g.passes
    assert g.oracle_success == 0.95 and g.toughest_success == 1.0


def test_a_learned_row_beats_only_below_the_stricter_threshold():
    jitter = np.random.default_rng(1).uniform(0.99, 1.01, 20)
    df = frame({"ref": BASE, "fair": BASE * 0.9, "close": BASE * 0.9 * 0.97 * jitter,
                "clear": BASE * 0.9 * 0.85 * jitter, "oracle": BASE * 0.6})
    t = against_toughest(df, "metric", ["ref", "fair"], "ref", "oracle")
    assert t.attrs["toughest"] == "fair"
    assert t.loc["close", "ratio_high"] < 1 and not t.loc["close", "beats"]  # below 1, not below 0.95
    assert t.loc["clear", "beats"] and not t.loc["fair", "beats"]
    assert np.isclose(t.loc["fair", "oracle_ratio"], 0.9 / 0.6)


def test_a_learned_row_that_fails_more_never_beats():
    df = frame({"ref": BASE, "learned": BASE * 0.5, "oracle": BASE * 0.4}, failed={"learned": [0]})
    t = against_toughest(df, "metric", ["ref"], "ref", "oracle")
    assert t.loc["learned", "ratio_high"] < 0.95 and not t.loc["learned", "beats"]
