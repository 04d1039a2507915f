"""The headroom gate of an experiment: how much a perfect-information row gains over the best fair row.

Among the ``fair`` rows (non-learned, not told what the platform cannot know), the *toughest* is the
one with the lowest primary paired ratio against ``reference``; the oracle's primary ratio against it
(failures at the horizon, :func:`~pgmarl_sumo.analysis.paired.paired_comparison`) gives the gap
``1 − ratio``. The gate passes when the whole 95% interval of the ratio lies below ``threshold``
(0.92: a gap of at least 8%) and the oracle failed no more of the paired episodes than that row did
(``docs/results/learning.md`` pre-registers the rule).
"""

from __future__ import annotations

import pandas as pd

from pgmarl_sumo.analysis.paired import paired_comparison

#: the gate's threshold on the oracle's ratio: a gap of at least 8%
GATE_RATIO = 0.92


def headroom_gate(df: pd.DataFrame, metric: str, oracle: str, fair: list[str], reference: str, *,
                  by: str = "strategy", threshold: float = GATE_RATIO) -> pd.Series:
    """The gate of ``oracle`` over the toughest of ``fair``: its name (``toughest``), the oracle's
    primary ratio and interval against it, the gap and the censored ratio, failures on each side, n, the
    success rate of each (``oracle_success``, ``toughest_success``, over all their episodes), and
    ``passes``."""
    against = paired_comparison(df, metric, reference, by=by)
    toughest = str(against.loc[fair, "ratio_gmean"].idxmin())
    table = paired_comparison(df, metric, toughest, by=by)
    r = table.loc[oracle]
    return pd.Series({
        "toughest": toughest, "ratio": r.ratio_gmean, "low": r.ratio_low, "high": r.ratio_high,
        "gap": 1.0 - r.ratio_gmean, "censored": r.censored_gmean, "n": int(r.n_paired),
        "oracle_failed": int(r.only_it_failed), "toughest_failed": int(r.only_reference_failed),
        "oracle_success": r.success, "toughest_success": table.loc[toughest, "success"],
        "passes": bool(r.ratio_high < threshold and r.only_it_failed <= r.only_reference_failed),
    })
