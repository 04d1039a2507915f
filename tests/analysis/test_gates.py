"""The headroom gate: against the toughest fair row, by the whole interval, failures counted."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pgmarl_sumo.analysis.gates import headroom_gate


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
