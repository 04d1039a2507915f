"""Descriptive statistics over record DataFrames, with intervals that respect each metric's range.

Every function takes a DataFrame and returns a new one; groups keep the order in
which they first appear. Proportions get Wilson score intervals, means,
interquartile means and ratios percentile bootstrap intervals (seeded, paired where
the data are); data without spread get an exact interval where one exists
(Clopper–Pearson for 0/n and n/n, the rule of three or the exact Poisson interval
for counts), else none, never a zero-width one. Every interval is clipped to its
metric's domain (:func:`metric_domain`) and is NaN below :data:`MIN_N` values. Rows
with a non-empty ``error`` are failed runs: left out of every statistic and counted
in ``n_failed``. ``docs/metrics.md`` states the rules every report shares.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

__all__ = [
    "MIN_N", "as_bool", "bootstrap_ci", "count_interval", "describe", "is_count", "is_failed", "iqm",
    "metric_domain",
    "rate_interval", "ratio_to", "seed_level", "success_rate", "training_curve",
]

DESCRIBE_COLUMNS = [
    "metric", "n", "n_failed", "mean", "std", "median", "q1", "q3", "iqr", "min", "max",
    "ci_low", "ci_high",
]
SEED_COLUMNS = ["iqm", "iqm_ci_low", "iqm_ci_high"]

N_RESAMPLES = 9999
"""Bootstrap resamples per interval."""
MIN_N = 5
"""Fewer values than this get no interval: a report says "too few"."""

PROPORTIONS = frozenset({"success", "rate", "last100_success"})
"""Metrics that are proportions (domain [0, 1])."""
UNBOUNDED = frozenset({"return", "reward"})
"""Metrics that may be negative."""


def wilson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion, in [0, 1] (``(nan, nan)`` for n = 0)."""
    if n == 0:
        return (np.nan, np.nan)
    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return _clip(float(ci.low), float(ci.high), (0.0, 1.0))


def rate_interval(successes: int, n: int, confidence: float = 0.95, *,
                  min_n: int = MIN_N) -> tuple[float, float]:
    """Interval of a proportion: Wilson score, or the exact Clopper–Pearson interval when every
    trial succeeded or every one failed (10/10 → [0.69, 1]); NaN below ``min_n`` trials.

    >>> [round(b, 3) for b in rate_interval(10, 10)]
    [0.692, 1.0]
    """
    if n < max(min_n, 1):
        return (np.nan, np.nan)
    if 0 < successes < n:
        return wilson(successes, n, confidence)
    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=confidence, method="exact")
    return _clip(float(ci.low), float(ci.high), (0.0, 1.0))


def count_interval(total: int, n: int, confidence: float = 0.95, *,
                   min_n: int = MIN_N) -> tuple[float, float]:
    """Exact interval of the mean of ``n`` counts summing to ``total``, for counts equal in every
    episode: the rule of three (``[0, 3/n]``) when none occurred, else the exact Poisson
    (Garwood) interval of the rate per episode; NaN below ``min_n`` episodes.

    >>> count_interval(0, 10)
    (0.0, 0.3)
    """
    if n < max(min_n, 1):
        return (np.nan, np.nan)
    if total == 0:
        return (0.0, 3.0 / n)
    alpha = 1 - confidence
    low = stats.chi2.ppf(alpha / 2, 2 * total) / 2
    high = stats.chi2.ppf(1 - alpha / 2, 2 * total + 2) / 2
    return float(low / n), float(high / n)


def metric_domain(metric: str, values: np.ndarray | None = None) -> tuple[float, float]:
    """The range a metric's values (and so its intervals) can take.

    Proportions (:data:`PROPORTIONS`, names ending ``_rate`` or ``_share``) lie in
    [0, 1]; returns and rewards are unbounded; every other metric of the records
    is a count, distance or time, ≥ 0 — unless ``values`` holds a negative
    number, in which case it is read as unbounded.
    """
    if metric in PROPORTIONS or metric.endswith(("_rate", "_share")):
        return 0.0, 1.0
    if metric in UNBOUNDED or (values is not None and np.any(np.asarray(values) < 0)):
        return -np.inf, np.inf
    return 0.0, np.inf


def _clip(low: float, high: float, domain: tuple[float, float]) -> tuple[float, float]:
    return float(np.clip(low, *domain)), float(np.clip(high, *domain))


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50% of values (25% trimmed at each end)."""
    return stats.trim_mean(x, 0.25, axis=axis)


def bootstrap_ci(
    samples: Sequence[np.ndarray],
    statistic: Callable[..., np.ndarray],
    domain: tuple[float, float] = (-np.inf, np.inf),
    *,
    confidence: float = 0.95,
    paired: bool = False,
    rng: np.random.Generator | None = None,
) -> tuple[float, float]:
    """Percentile bootstrap interval of a vectorised ``statistic(*samples, axis=-1)``,
    clipped to ``domain``.

    ``paired`` resamples the samples' positions together (they must be equally
    long). NaN when any sample has fewer than two values or no sample has
    spread (a zero-width interval would claim a certainty the data do not
    give). ``rng`` defaults to a generator seeded with 0, so a report's
    intervals are reproducible.
    """
    samples = [np.asarray(s, dtype=float) for s in samples]
    if min(s.size for s in samples) < 2 or all(np.ptp(s) == 0 for s in samples):
        return np.nan, np.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        res = stats.bootstrap(
            samples, statistic, n_resamples=N_RESAMPLES, confidence_level=confidence,
            method="percentile", paired=paired, vectorized=True,
            rng=np.random.default_rng(0) if rng is None else rng,
        )
    low, high = res.confidence_interval
    if not (np.isfinite(low) and np.isfinite(high)):
        return np.nan, np.nan
    return _clip(low, high, domain)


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


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


def is_count(metric: str, values: np.ndarray) -> bool:
    """Whether a metric is a count: whole non-negative values and no unit in its name (``_s``,
    ``_m``: times and distances are measured, not counted)."""
    values = np.asarray(values, dtype=float)
    return (not metric.endswith(("_s", "_m")) and bool(np.all(values >= 0))
            and bool(np.all(np.mod(values, 1) == 0)))


def _no_spread_interval(metric: str, x: np.ndarray, domain: tuple[float, float], confidence: float,
                        min_n: int) -> tuple[float, float]:
    """The exact interval of values that are all equal: Clopper–Pearson for a 0/1 proportion,
    :func:`count_interval` for a count (:func:`is_count`), none (NaN) for anything else."""
    value = x[0]
    if domain == (0.0, 1.0) and value in (0.0, 1.0):
        return rate_interval(int(value) * x.size, x.size, confidence, min_n=min_n)
    if domain != (0.0, 1.0) and is_count(metric, x):
        return count_interval(int(value) * x.size, x.size, confidence, min_n=min_n)
    return np.nan, np.nan


def _summary(
    metric: str, x: np.ndarray, domain: tuple[float, float], confidence: float,
    rng: np.random.Generator | None, min_n: int,
) -> dict[str, float]:
    if x.size == 0:
        return {k: np.nan for k in DESCRIBE_COLUMNS[3:]}
    q1, median, q3 = np.percentile(x, [25, 50, 75])
    if x.size < min_n:
        ci_low, ci_high = np.nan, np.nan
    elif np.ptp(x) == 0:
        ci_low, ci_high = _no_spread_interval(metric, x, domain, confidence, min_n)
    else:
        ci_low, ci_high = bootstrap_ci([x], _mean, domain, confidence=confidence, rng=rng)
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


def _values(df: pd.DataFrame, metric: str) -> np.ndarray:
    return pd.to_numeric(df[metric], errors="raise").dropna().to_numpy(dtype=float)


def describe(
    df: pd.DataFrame,
    by: str | Sequence[str],
    metrics: Sequence[str],
    confidence: float = 0.95,
    *,
    rng: np.random.Generator | None = None,
    min_n: int = MIN_N,
) -> pd.DataFrame:
    """One row per group and metric: n, n_failed, mean, std, median, q1, q3, iqr, min, max,
    ci_low, ci_high.

    The interval is the percentile bootstrap interval of the mean
    (:func:`bootstrap_ci`, clipped to :func:`metric_domain`); NaN below ``min_n``
    observations; when every value is equal, the exact interval of a 0/1 proportion
    (:func:`rate_interval`) or a count (:func:`count_interval`), NaN for other
    metrics. ``std`` is the sample
    std (``ddof=1``, NaN for one value). Quartiles use linear interpolation, as
    matplotlib's box plots do. NaN values of a metric are dropped; failed runs
    (see :func:`is_failed`) are excluded and counted.
    """
    by = _by_list(by)
    failed = is_failed(df)
    rows = []
    for key in _group_keys(df, by):
        group = _select(df, by, key)
        ok = group[~failed.loc[group.index]]
        n_failed = int(failed.loc[group.index].sum())
        for metric in metrics:
            x = _values(ok, metric)
            domain = metric_domain(metric, _values(df, metric))
            rows.append(
                dict(zip(by, key, strict=True))
                | {"metric": metric, "n": int(x.size), "n_failed": n_failed}
                | _summary(metric, x, domain, confidence, rng, min_n)
            )
    return pd.DataFrame(rows, columns=by + DESCRIBE_COLUMNS)


def success_rate(
    df: pd.DataFrame,
    by: str | Sequence[str],
    success: str = "success",
    confidence: float = 0.95,
    *,
    min_n: int = MIN_N,
) -> pd.DataFrame:
    """Per group: n, n_failed, successes, rate and its interval (ci_low, ci_high,
    :func:`rate_interval`: Wilson, exact for 0/n and n/n, NaN below ``min_n``).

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
        low, high = rate_interval(k, n, confidence, min_n=min_n)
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


def _ratio_of(stat: str) -> Callable[..., np.ndarray]:
    fn = getattr(np, stat)

    def ratio(x: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
        return fn(x, axis=axis) / fn(b, axis=axis)

    return ratio


def ratio_to(
    df: pd.DataFrame,
    by: str,
    metric: str,
    baseline: Hashable,
    pair_on: str | Sequence[str] | None = None,
    stat: str = "mean",
    confidence: float = 0.95,
    *,
    rng: np.random.Generator | None = None,
    ci: bool = True,
) -> pd.DataFrame:
    """Per group of ``by``: the ratio of the metric's ``stat`` ("mean" or "median") to the
    baseline group's, with a bootstrap interval (NaN without ``ci``: no resampling).

    With ``pair_on`` (e.g. ``"iteration"`` or ``["seed", "iteration"]``) each
    group is compared only on the keys it shares with the baseline (rows sharing a
    key are averaged first), so both sides cover the same scenarios, and the
    bootstrap resamples the pairs. Without it all rows of both groups are used
    and resampled independently. Columns: ``by``, n and n_baseline
    (observations on each side; equal, the number of pairs, when paired), value,
    baseline_value, ratio, ci_low, ci_high (≥ 0 for a non-negative metric; NaN
    with fewer than two values a side or a zero baseline). Failed runs are
    excluded. Raises ``KeyError`` when the baseline group is absent.
    """
    if stat not in ("mean", "median"):
        raise ValueError(f"stat must be 'mean' or 'median', not {stat!r}")
    ok = df[~is_failed(df)]
    ok = ok[ok[metric].notna()]
    base = ok[ok[by] == baseline]
    if base.empty:
        raise KeyError(f"baseline {baseline!r} not found in column {by!r}")
    lo, _ = metric_domain(metric, ok[metric].to_numpy(float))
    domain = (0.0, np.inf) if lo >= 0 else (-np.inf, np.inf)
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
        low, high = (
            bootstrap_ci([x, b], _ratio_of(stat), domain, confidence=confidence,
                         paired=bool(keys), rng=rng)
            if base_value and ci else (np.nan, np.nan)
        )
        rows.append(
            {
                by: name,
                "n": int(x.size),
                "n_baseline": int(b.size),
                "value": value,
                "baseline_value": base_value,
                "ratio": value / base_value if base_value else np.nan,
                "ci_low": low,
                "ci_high": high,
            }
        )
    columns = [by, "n", "n_baseline", "value", "baseline_value", "ratio", "ci_low", "ci_high"]
    return pd.DataFrame(rows, columns=columns)


def _seed_iqm(
    metric: str, per_seed: list[np.ndarray], domain: tuple[float, float], confidence: float,
    rng: np.random.Generator | None,
) -> tuple[float, float, float]:
    """IQM over all values of all seeds, and its bootstrap interval resampling whole seeds."""
    if not per_seed:
        return np.nan, np.nan, np.nan
    values = np.concatenate(per_seed)
    value = float(iqm(values))
    if len(per_seed) < 2:
        return value, np.nan, np.nan
    if np.ptp(values) == 0:
        return value, *_no_spread_interval(metric, values, domain, confidence, 2)

    def statistic(idx: np.ndarray, axis: int = -1) -> np.ndarray:
        # The IQM depends only on which seeds were drawn (a multiset): compute it once each.
        flat = np.sort(idx.reshape(-1, idx.shape[-1]), axis=1)
        drawn, inverse = np.unique(flat, axis=0, return_inverse=True)
        per_draw = np.array([iqm(np.concatenate([per_seed[i] for i in row])) for row in drawn])
        return per_draw[inverse.ravel()].reshape(idx.shape[:-1])

    with np.errstate(invalid="ignore"):
        res = stats.bootstrap(
            (np.arange(len(per_seed)),), statistic, n_resamples=N_RESAMPLES,
            confidence_level=confidence, method="percentile", vectorized=True,
            rng=np.random.default_rng(0) if rng is None else rng,
        )
    return value, *_clip(*res.confidence_interval, domain)


def seed_level(
    df: pd.DataFrame,
    by: str | Sequence[str],
    metrics: Sequence[str],
    seed_col: str = "seed",
    confidence: float = 0.95,
    *,
    rng: np.random.Generator | None = None,
) -> pd.DataFrame:
    """Statistics across training seeds, where episodes of one seed are not independent.

    :func:`describe`'s columns over the per-seed means (``n`` is the number of
    seeds, ``n_failed`` the failed runs before averaging), plus the
    interquartile mean of all episodes (``iqm``) with a bootstrap interval that
    resamples whole seeds (``iqm_ci_low``, ``iqm_ci_high``; NaN for one seed) —
    the aggregate rliable recommends for few runs of a continuous score. For a
    0/1 metric such as success, report ``mean``: trimming a binary sample's
    quartiles distorts the rate.
    """
    by = _by_list(by)
    failed = is_failed(df)
    ok = df[~failed]
    per_seed = (
        ok.groupby(by + [seed_col], sort=False, dropna=False)[list(metrics)]
        .mean()
        .reset_index()
    )
    out = describe(per_seed, by, metrics, confidence, rng=rng, min_n=2)
    out["n_failed"] = [
        int(failed.loc[_select(df, by, key).index].sum())
        for key in out[by].itertuples(index=False, name=None)
    ]
    extra = []
    for row in out[by + ["metric"]].itertuples(index=False, name=None):
        *key, metric = row
        group = _select(ok, by, tuple(key))
        seeds = [_values(g, metric) for _, g in group.groupby(seed_col, sort=False)]
        seeds = [s for s in seeds if s.size]
        domain = metric_domain(metric, _values(df, metric))
        extra.append(_seed_iqm(metric, seeds, domain, confidence, rng))
    return pd.concat([out, pd.DataFrame(extra, columns=SEED_COLUMNS, index=out.index)], axis=1)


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
