"""GitHub-flavoured markdown tables, with no dependency beyond pandas."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from .labels import strategy_label
from .stats import MIN_N, N_RESAMPLES, describe, is_failed, success_rate

__all__ = ["INTERVAL_NOTE", "interval", "strategy_table", "table"]

INTERVAL_NOTE = (f"`[too few]`: fewer than {MIN_N} values, no interval is claimed; `[no spread]`: every "
                 "value equal and no exact interval exists for the metric.")
"""What the two interval labels of :func:`interval` mean, for a note under a table."""


def _cell(value: object, floatfmt: str) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(value)
    if isinstance(value, float | np.floating):
        return "n/a" if np.isnan(value) else format(value, floatfmt)
    if value is None or value is pd.NA or value is pd.NaT:
        return "n/a"
    return str(value).replace("|", "\\|").replace("\n", " ")


def table(df: pd.DataFrame, floatfmt: str = ".2f") -> str:
    """``df`` as a GitHub markdown table (the index is not written).

    Floats use ``floatfmt``, missing values read ``n/a``, booleans ``yes``/``no``;
    numeric columns are right-aligned. ``|`` in text is escaped.
    """
    header = "| " + " | ".join(_cell(str(c), floatfmt) for c in df.columns) + " |"
    align = "| " + " | ".join(
        "---:" if pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c])
        else "---"
        for c in df.columns
    ) + " |"
    rows = [
        "| " + " | ".join(_cell(v, floatfmt) for v in row) + " |"
        for row in df.itertuples(index=False, name=None)
    ]
    return "\n".join([header, align, *rows])


def interval(value: float, low: float, high: float, n: int, fmt: str, *, min_n: int = MIN_N) -> str:
    """``value [low, high]``; without an interval ``value [too few]`` below ``min_n`` values and
    ``value [no spread]`` otherwise (see :data:`INTERVAL_NOTE`), a zero-width one included;
    ``n/a`` without a value."""
    if n == 0 or np.isnan(value):
        return "n/a"
    if np.isnan(low) or np.isnan(high) or low == high:
        return f"{value:{fmt}} [{'too few' if n < min_n else 'no spread'}]"
    return f"{value:{fmt}} [{low:{fmt}}, {high:{fmt}}]"


def _ms_per_decision(df: pd.DataFrame, by: str) -> pd.Series:
    """Decision time in ms per decision and group: summed seconds × 1000 / summed decisions."""
    seconds = "exec_s" if "exec_s" in df.columns else "compute_s"
    if seconds not in df.columns or "decisions" not in df.columns:
        return pd.Series(np.nan, index=df[by].drop_duplicates())
    sums = df.groupby(by, sort=False)[[seconds, "decisions"]].sum()
    return 1000 * sums[seconds] / sums["decisions"].where(sums["decisions"] > 0)


def strategy_table(
    df: pd.DataFrame,
    metrics: Sequence[str],
    by: str = "strategy",
    confidence: float = 0.95,
    floatfmt: str = ".1f",
    label: Callable[[str], str] = strategy_label,
) -> str:
    """Per strategy: n, each metric's mean [bootstrap CI] and median (IQR), success rate
    [Wilson CI] and milliseconds per decision, as a markdown table (success reads
    ``n/a`` without a ``success`` column). ``label`` names the rows (default: the
    paper's names; ``str`` keeps the strategy ids, as the SUMO reports' other tables do).

    Works on the grid's ``eval`` records (time from ``exec_s``) and on SUMO
    ``episodes`` (time from ``compute_s``); the time column reads ``n/a`` when
    there is no ``decisions`` column. Failed runs are excluded from every
    column and counted in a note under the table.
    """
    ok = df[~is_failed(df)]
    stats = describe(df, by, metrics, confidence).set_index([by, "metric"])
    names = list(df[by].drop_duplicates())
    pct = f"{100 * confidence:g}%"
    out = pd.DataFrame({"Strategy": [label(s) for s in names]})
    out["n"] = [int((ok[by] == s).sum()) for s in names]
    for metric in metrics:
        rows = [stats.loc[(s, metric)] for s in names]
        label = metric.replace("_", " ")
        out[f"{label} mean [{pct} CI]"] = [
            interval(r["mean"], r["ci_low"], r["ci_high"], r["n"], floatfmt) for r in rows
        ]
        out[f"{label} median (IQR)"] = [
            f"{_cell(r['median'], floatfmt)} ({_cell(r['iqr'], floatfmt)})" for r in rows
        ]
    if "success" in df.columns:
        rates = success_rate(df, by, confidence=confidence).set_index(by)
        out[f"success [{pct} CI]"] = [
            interval(rates.at[s, "rate"], rates.at[s, "ci_low"], rates.at[s, "ci_high"],
                     rates.at[s, "n"], ".0%")
            for s in names
        ]
    else:
        out[f"success [{pct} CI]"] = "n/a"
    ms = _ms_per_decision(ok, by)
    out["ms / decision"] = [ms.get(s, np.nan) for s in names]
    text = table(out, floatfmt=".3g")
    text += (f"\n\nn: episodes per strategy. Intervals: {pct} percentile bootstrap of the mean "
             f"({N_RESAMPLES} resamples, seeded), Wilson score for success (Clopper–Pearson when every "
             "episode succeeded or none did); a count equal in every episode gets the exact Poisson "
             f"interval (the rule of three when zero). {INTERVAL_NOTE}")
    n_failed = int(is_failed(df).sum())
    if n_failed:
        text += f"\n\n{n_failed} run(s) ended with an error and are excluded from the table."
    return text
