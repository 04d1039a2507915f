"""The headroom gate of an experiment: how much a perfect-information row gains over the best fair row.

Among the ``fair`` rows (non-learned, not told what the platform cannot know), the *toughest* is the
one with the lowest primary paired ratio against ``reference``; the oracle's primary ratio against it
(failures at the horizon, :func:`~pgmarl_sumo.analysis.paired.paired_comparison`) gives the gap
``1 − ratio``. The gate passes when the whole 95% interval of the ratio lies below ``threshold``
(0.92: a gap of at least 8%) and the oracle failed no more of the paired episodes than that row did
(``docs/results/learning.md`` pre-registers the rule). Once a gate passes, :func:`against_toughest`
gives every row of the experiment its verdict against the same toughest row, at the stricter
threshold of a learned row (0.95).
"""

from __future__ import annotations

import pandas as pd

from pgmarl_sumo.analysis.paired import BEATS, paired_comparison, verdict

#: the gate's threshold on the oracle's ratio: a gap of at least 8%
GATE_RATIO = 0.92
#: a learned row *beats* the toughest row only when its whole interval lies below this
BEATS_RATIO = 0.95


def toughest_row(df: pd.DataFrame, metric: str, fair: list[str], reference: str, *,
                 by: str = "strategy") -> str:
    """The one of ``fair`` with the lowest primary paired ratio of ``metric`` against ``reference``."""
    return str(paired_comparison(df, metric, reference, by=by).loc[fair, "ratio_gmean"].idxmin())


def headroom_gate(df: pd.DataFrame, metric: str, oracle: str, fair: list[str], reference: str, *,
                  by: str = "strategy", threshold: float = GATE_RATIO) -> pd.Series:
    """The gate of ``oracle`` over the toughest of ``fair``: its name (``toughest``), the oracle's
    primary ratio and interval against it, the gap and the censored ratio, failures on each side, n, the
    success rate of each (``oracle_success``, ``toughest_success``, over all their episodes), and
    ``passes``."""
    toughest = toughest_row(df, metric, fair, reference, by=by)
    table = paired_comparison(df, metric, toughest, by=by)
    r = table.loc[oracle]
    return pd.Series({
        "toughest": toughest, "ratio": r.ratio_gmean, "low": r.ratio_low, "high": r.ratio_high,
        "gap": 1.0 - r.ratio_gmean, "censored": r.censored_gmean, "n": int(r.n_paired),
        "oracle_failed": int(r.only_it_failed), "toughest_failed": int(r.only_reference_failed),
        "oracle_success": r.success, "toughest_success": table.loc[toughest, "success"],
        "passes": bool(r.ratio_high < threshold and r.only_it_failed <= r.only_reference_failed),
    })


def against_toughest(df: pd.DataFrame, metric: str, fair: list[str], reference: str, oracle: str, *,
                     by: str = "strategy", threshold: float = BEATS_RATIO) -> pd.DataFrame:
    """Every row's :func:`~pgmarl_sumo.analysis.paired.paired_comparison` against the toughest of
    ``fair`` (its name in ``df.attrs["toughest"]``), with ``verdict`` at ``threshold``, the row's mean
    ``metric`` (``mean``) and its primary ratio and interval against ``oracle`` (``oracle_ratio``,
    ``oracle_low``, ``oracle_high``). ``beats`` is true only for the rows whose verdict is *beats it*."""
    toughest = toughest_row(df, metric, fair, reference, by=by)
    table = paired_comparison(df, metric, toughest, by=by)
    table["verdict"] = [verdict(r, threshold) for _, r in table.iterrows()]
    table.loc[toughest, "verdict"] = "(the toughest row)"
    table["beats"] = table["verdict"] == BEATS
    table["mean"] = df.groupby(by)[metric].mean()
    to_oracle = paired_comparison(df, metric, oracle, by=by)
    columns = {"ratio_gmean": "oracle_ratio", "ratio_low": "oracle_low", "ratio_high": "oracle_high"}
    table[list(columns.values())] = to_oracle[list(columns)]
    table.attrs["toughest"] = toughest
    return table
