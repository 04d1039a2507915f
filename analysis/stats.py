"""Descriptive statistics over record DataFrames.

Every function takes a DataFrame and returns a new one; nothing is modified in
place. Groups keep the order in which they first appear in the input, so a
report lists strategies in the order they were run.

Rows whose ``error`` column holds a non-empty string are *failed runs* (the
episode crashed rather than merely missing tasks): they are left out of every
statistic and counted in an ``n_failed`` column instead.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

__all__ = [
    "as_bool", "describe", "is_failed", "ratio_to", "seed_level", "success_rate", "training_curve",
]

DESCRIBE_COLUMNS = [
    "metric", "n", "n_failed", "mean", "std", "median", "q1", "q3", "iqr", "min", "max",
    "ci_low", "ci_high",
]


def _by_list(by: str | Sequence[str]) -> list[str]:
    return [by] if isinstance(by, str) else list(by)


def is_failed(df: pd.DataFrame) -> pd.Series:
    """Boolean mask of rows whose ``error`` column is a non-empty string.

    A frame without an ``error`` column has no failed rows.
    """
    if "error" not in df.columns:
        return pd.Series(False, index=df.index)
    err = df["error"]
    return err.notna() & (err.astype(str).str.strip() != "")


def as_bool(values: pd.Series) -> pd.Series:
    """A success-like column as booleans; accepts bools, numbers (non-zero is true) and
    "true"/"false"/"1"/"0" text. Missing values read as false."""
    if pd.api.types.is_bool_dtype(values):
        return values.fillna(False).astype(bool)
    if pd.api.types.is_numeric_dtype(values):
        return values.fillna(0) != 0
    text = values.astype(str).str.strip().str.lower()
    unknown = ~text.isin(["true", "false", "1", "0"]) & values.notna()
    if unknown.any():
        raise ValueError(f"cannot read {values[unknown].iloc[0]!r} as a boolean")
    return text.isin(["true", "1"])


def _t_interval(x: np.ndarray, confidence: float) -> tuple[float, float]:
    """Student-t interval of the mean; collapses to the mean for n = 1 or zero spread."""
    mean = float(np.mean(x))
    if x.size < 2:
        return mean, mean
    sem = float(np.std(x, ddof=1)) / np.sqrt(x.size)
    if sem == 0.0:
        return mean, mean
    half = float(stats.t.ppf(0.5 + confidence / 2, df=x.size - 1)) * sem
    return mean - half, mean + half


def _summary(x: np.ndarray, confidence: float) -> dict[str, float]:
    if x.size == 0:
        return {k: np.nan for k in DESCRIBE_COLUMNS[3:]}
    q1, median, q3 = np.percentile(x, [25, 50, 75])
    ci_low, ci_high = _t_interval(x, confidence)
    return {
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size > 1 else np.nan,
        "median": float(median),
        "q1": float(q1),
        "q3": float(q3),
        "iqr": float(q3 - q1),
        "min": float(np.min(x)),
        "max": float(np.max(x)),
        "ci_low": ci_low,
        "ci_high": ci_high,
    }


def _group_keys(df: pd.DataFrame, by: list[str]) -> list[tuple]:
    return list(df[by].drop_duplicates().itertuples(index=False, name=None))


def _select(df: pd.DataFrame, by: list[str], key: tuple) -> pd.DataFrame:
    mask = np.ones(len(df), dtype=bool)
    for col, value in zip(by, key, strict=True):
        col_values = df[col]
        mask &= col_values.isna().to_numpy() if pd.isna(value) else (col_values == value).to_numpy()
    return df[mask]


def describe(
    df: pd.DataFrame,
    by: str | Sequence[str],
    metrics: Sequence[str],
    confidence: float = 0.95,
) -> pd.DataFrame:
    """One row per group and metric: n, n_failed, mean, std, median, q1, q3, iqr, min, max,
    ci_low, ci_high.

    The interval is the Student-t confidence interval of the mean (sample std,
    ``ddof=1``); a single observation or zero variance gives ``ci_low = ci_high =
    mean`` and a single observation a NaN ``std``. Quartiles use linear
    interpolation, as matplotlib's box plots do. NaN values of a metric are
    dropped; failed runs (see :func:`is_failed`) are excluded and counted.
    """
    by = _by_list(by)
    failed = is_failed(df)
    rows = []
    for key in _group_keys(df, by):
        group = _select(df, by, key)
        ok = group[~failed.loc[group.index]]
        n_failed = int(failed.loc[group.index].sum())
        for metric in metrics:
            x = pd.to_numeric(ok[metric], errors="raise").dropna().to_numpy(dtype=float)
            rows.append(
                dict(zip(by, key, strict=True))
                | {"metric": metric, "n": int(x.size), "n_failed": n_failed}
                | _summary(x, confidence)
            )
    return pd.DataFrame(rows, columns=by + DESCRIBE_COLUMNS)


def _wilson(successes: int, n: int, confidence: float) -> tuple[float, float]:
    if n == 0:
        return np.nan, np.nan
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = successes / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z / denom * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    return max(0.0, centre - half), min(1.0, centre + half)


def success_rate(
    df: pd.DataFrame,
    by: str | Sequence[str],
    success: str = "success",
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Per group: n, n_failed, successes, rate and its Wilson score interval (ci_low, ci_high).

    Failed runs (see :func:`is_failed`) are excluded from ``n`` and counted in
    ``n_failed``; an empty group has a NaN rate and interval.
    """
    by = _by_list(by)
    failed = is_failed(df)
    rows = []
    for key in _group_keys(df, by):
        group = _select(df, by, key)
        group_failed = failed.loc[group.index]
        ok = as_bool(group.loc[~group_failed, success])
        n, k = int(ok.size), int(ok.sum())
        low, high = _wilson(k, n, confidence)
        rows.append(
            dict(zip(by, key, strict=True))
            | {
                "n": n,
                "n_failed": int(group_failed.sum()),
                "successes": k,
                "rate": k / n if n else np.nan,
                "ci_low": low,
                "ci_high": high,
            }
        )
    columns = ["n", "n_failed", "successes", "rate", "ci_low", "ci_high"]
    return pd.DataFrame(rows, columns=by + columns)


def ratio_to(
    df: pd.DataFrame,
    by: str,
    metric: str,
    baseline: Hashable,
    pair_on: str | Sequence[str] | None = None,
    stat: str = "mean",
) -> pd.DataFrame:
    """Per group of ``by``: the ratio of the metric's ``stat`` ("mean" or "median") to the
    baseline group's.

    With ``pair_on`` (e.g. ``"iteration"`` or ``["seed", "iteration"]``) each
    group is compared only on the keys it shares with the baseline (rows sharing a
    key are averaged first), so both sides cover the same scenarios.
    Without it all rows of both groups are used. Columns: ``by``, n and
    n_baseline (observations on each side; equal, the number of pairs, when
    paired), value, baseline_value, ratio. Failed runs are excluded. Raises ``KeyError``
    when the baseline group is absent.
    """
    if stat not in ("mean", "median"):
        raise ValueError(f"stat must be 'mean' or 'median', not {stat!r}")
    ok = df[~is_failed(df)]
    ok = ok[ok[metric].notna()]
    base = ok[ok[by] == baseline]
    if base.empty:
        raise KeyError(f"baseline {baseline!r} not found in column {by!r}")
    keys = _by_list(pair_on) if pair_on is not None else []
    if keys:
        base = base.groupby(keys, sort=False)[metric].mean().rename("_base").reset_index()
    rows = []
    for name in ok[by].drop_duplicates():
        group = ok[ok[by] == name]
        if keys:
            group = group.groupby(keys, sort=False)[metric].mean().reset_index()
            pairs = group.merge(base, on=keys, how="inner")
            x, b = pairs[metric].to_numpy(float), pairs["_base"].to_numpy(float)
        else:
            x, b = group[metric].to_numpy(float), base[metric].to_numpy(float)
        value = float(getattr(np, stat)(x)) if x.size else np.nan
        base_value = float(getattr(np, stat)(b)) if b.size else np.nan
        rows.append(
            {
                by: name,
                "n": int(x.size),
                "n_baseline": int(b.size),
                "value": value,
                "baseline_value": base_value,
                "ratio": value / base_value if base_value else np.nan,
            }
        )
    return pd.DataFrame(rows, columns=[by, "n", "n_baseline", "value", "baseline_value", "ratio"])


def seed_level(
    df: pd.DataFrame,
    by: str | Sequence[str],
    metrics: Sequence[str],
    seed_col: str = "seed",
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Two-level statistics: each metric is first averaged per seed, then described across
    seeds.

    Use it for ablations over several training seeds, where episodes of one
    seed are not independent. The result has :func:`describe`'s columns; ``n``
    is the number of seeds, ``n_failed`` the failed runs before averaging.
    """
    by = _by_list(by)
    failed = is_failed(df)
    per_seed = (
        df[~failed]
        .groupby(by + [seed_col], sort=False, dropna=False)[list(metrics)]
        .mean()
        .reset_index()
    )
    out = describe(per_seed, by, metrics, confidence)
    out["n_failed"] = [
        int(failed.loc[_select(df, by, key).index].sum())
        for key in out[by].itertuples(index=False, name=None)
    ]
    return out


def training_curve(
    train_log: pd.DataFrame, metric: str, window: int = 100, seed_col: str = "seed"
) -> pd.DataFrame:
    """Trailing rolling mean of a training metric over ``window`` episodes.

    Indexed by episode, one column per training seed (a single column ``0``
    when the log has no ``seed_col``); the first episodes average what is
    available so far (``min_periods=1``).
    """
    if window < 1:
        raise ValueError(f"window must be at least 1, not {window}")
    seeds = train_log[seed_col] if seed_col in train_log.columns else 0
    wide = (
        train_log.assign(_seed=seeds)
        .pivot_table(index="episode", columns="_seed", values=metric, aggfunc="mean", sort=True)
        .rename_axis(columns=None)
    )
    return wide.rolling(window, min_periods=1).mean()
