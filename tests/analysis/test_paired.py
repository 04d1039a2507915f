"""Paired comparisons and the verdict rule: failures count at the horizon, censoring cannot flatter."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.analysis.paired import BEATS, EVEN, LOSES, paired_comparison, paired_markdown, verdict

HORIZON = 1800.0


def _frame(ref: list[float], row: list[float], horizon: float = HORIZON) -> pd.DataFrame:
    """Two strategies on the same episodes; a value at the horizon is a failed episode."""
    n = len(ref)
    values = ref + row
    return pd.DataFrame({"strategy": ["ref"] * n + ["s"] * n, "episode": list(range(n)) * 2,
                         "makespan_s": values, "success": [v < horizon for v in values]})


def test_the_primary_ratio_counts_a_failed_episode_at_the_horizon_and_the_censored_one_drops_it():
    df = _frame([100.0, 100.0, 100.0, HORIZON], [80.0, 100.5, 150.0, 90.0])
    t = paired_comparison(df, "makespan_s", "ref").loc["s"]
    assert t.n_both_finished == 3 and t.n_paired == 4
    assert abs(t.censored_gmean - (0.8 * 1.005 * 1.5) ** (1 / 3)) < 1e-12
    assert abs(t.ratio_gmean - (0.8 * 1.005 * 1.5 * 90.0 / HORIZON) ** (1 / 4)) < 1e-12
    assert (t.wins, t.ties, t.losses) == (2, 1, 1)  # the reference's failure is the row's win
    assert (t.only_it_failed, t.only_reference_failed) == (0, 1)
    assert t.success == 1.0 and t.success_low < 1.0
    assert t.ratio_low <= t.ratio_gmean <= t.ratio_high


def test_a_row_that_fails_its_hardest_episodes_is_never_beats():
    """Finishing 16 easy episodes 20% faster and failing the 4 hardest: the censored ratio over the
    episodes both finished (the old rule) is wholly below 1; the verdict must not be *beats*."""
    rng = np.random.default_rng(3)
    ref = list(300 + 100 * rng.random(20))
    hard = np.argsort(ref)[-4:]
    row = [HORIZON if i in hard else 0.8 * r for i, r in enumerate(ref)]
    t = paired_comparison(_frame(ref, row), "makespan_s", "ref").loc["s"]
    assert t.censored_high < 1  # the old rule's "beats it"
    assert verdict(t) != BEATS and t.only_it_failed == 4


def test_a_faster_row_that_fails_more_is_not_beats_even_when_the_primary_interval_is_below_1():
    ref = [400.0] * 19 + [1000.0]
    row = [200.0] * 18 + [HORIZON, 500.0]  # one failure more than the reference, yet far faster
    ref[18] = 450.0
    t = paired_comparison(_frame(ref, row), "makespan_s", "ref").loc["s"]
    assert t.ratio_high < 1 and t.only_it_failed == 1 > t.only_reference_failed
    assert verdict(t) == EVEN
    same = paired_comparison(_frame(ref, [200.0] * 19 + [500.0]), "makespan_s", "ref").loc["s"]
    assert verdict(same) == BEATS  # the same speed without the failure


def test_losing_and_the_threshold():
    ref = [300.0 + i for i in range(10)]
    t = paired_comparison(_frame(ref, [1.2 * r for r in ref]), "makespan_s", "ref").loc["s"]
    assert verdict(t) == LOSES
    near = paired_comparison(_frame(ref, [0.97 * r for r in ref]), "makespan_s", "ref").loc["s"]
    assert verdict(near) == BEATS and verdict(near, threshold=0.95) == EVEN


def test_paired_comparison_counts_an_episode_not_run_nowhere():
    df = pd.DataFrame({"strategy": ["ref", "ref", "s", "s"], "episode": [0, 1, 0, 1],
                       "makespan_s": [100.0, np.nan, 110.0, np.nan], "success": [True, np.nan, True, np.nan]})
    t = paired_comparison(df, "makespan_s", "ref").loc["s"]
    assert (t.n_episodes, t.success, t.n_paired) == (1, 1.0, 1)
    df.loc[3, "success"] = False  # a result: the episode failed
    assert paired_comparison(df, "makespan_s", "ref").loc["s", "success"] == 0.5


@pytest.mark.parametrize("values", [[1.0], [2.0, 2.0], [0.5, 3.0], [1.0, 1.0, 1.0]])
def test_paired_intervals_stay_positive_and_say_n_a_for_one_pair(values):
    n = len(values)
    df = pd.DataFrame({"strategy": ["ref"] * n + ["s"] * n, "episode": list(range(n)) * 2,
                       "makespan_s": [1.0] * n + values, "success": [True] * (2 * n)})
    t = paired_comparison(df, "makespan_s", "ref")
    md = paired_markdown(t, "ref")
    if n == 1:
        assert "n/a (n = 1)" in md
    else:
        assert 0 < t.loc["s", "ratio_low"] <= t.loc["s", "ratio_high"]
    assert (t.success_high <= 1).all() and (t.success_low >= 0).all()


def test_the_markdown_table_shows_both_measures_and_the_verdict():
    ref = [300.0 + i for i in range(10)]
    md = paired_markdown(paired_comparison(_frame(ref, [0.5 * r for r in ref]), "makespan_s", "ref"), "ref")
    row = next(line for line in md.splitlines() if line.startswith("| s |"))
    assert row.count("0.500 [0.500, 0.500] (10)") == 2 and row.endswith(f"| {BEATS} |")
