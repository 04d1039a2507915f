"""Paired comparison of strategies that ran on the same episodes, scored so that failing cannot flatter.

Per strategy against a reference, over the episodes both ran: the *primary* per-episode ratio
``metric / reference metric`` with each failed episode at the value its record holds (the makespan at
the horizon), and beside it the *censored* ratio over the episodes both finished; each summarised by
its geometric mean with a seeded bootstrap 95% interval, the primary one also by its median and
win/tie/loss counts (a tie is within ``tie`` of 1). Success over all episodes gets a Wilson interval.
:func:`verdict` is the one rule every report applies (``docs/metrics.md``): *beats* needs the primary
interval wholly below the threshold and a success rate not lower on the paired episodes.

>>> import pandas as pd
>>> df = pd.DataFrame({"strategy": ["a", "a", "b", "b"], "episode": [0, 1, 0, 1],
...                    "makespan_s": [100.0, 200.0, 90.0, 220.0], "success": [True] * 4})
>>> paired_comparison(df, "makespan_s", "a").loc["b", ["n_paired", "wins", "losses"]].tolist()
[2, 1, 1]
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from pgmarl_sumo.analysis.stats import wilson

#: the verdicts :func:`verdict` gives
BEATS, LOSES, EVEN, TOO_FEW = "beats it", "loses", "no clear difference", "too few paired episodes"


def geometric_mean_ci(
    ratios: np.ndarray, seed: int = 0, confidence: float = 0.95
) -> tuple[float, float, float]:
    """Geometric mean of positive ``ratios`` and a bootstrap interval (``nan`` bounds for n < 2)."""
    logs = np.log(ratios)
    if logs.size == 0:
        return np.nan, np.nan, np.nan
    mean = float(np.exp(logs.mean()))
    if logs.size < 2:
        return mean, np.nan, np.nan
    if np.ptp(logs) == 0:
        return mean, mean, mean
    res = stats.bootstrap((logs,), np.mean, confidence_level=confidence, n_resamples=2000,
                          random_state=np.random.default_rng(seed), method="percentile")
    return mean, float(np.exp(res.confidence_interval.low)), float(np.exp(res.confidence_interval.high))


def _ratios(row: pd.Series, ref: pd.Series) -> np.ndarray:
    ratio = (row / ref).to_numpy(dtype=float)
    return ratio[np.isfinite(ratio) & (ratio > 0)]


def paired_comparison(
    df: pd.DataFrame, metric: str, reference: str, *, by: str = "strategy", pair_on: str = "episode",
    ok: str = "success", tie: float = 0.01, seed: int = 0,
) -> pd.DataFrame:
    """One row per strategy (the reference included, as 1.0) indexed by ``by``; see the module docstring.

    Columns: ``n_episodes``, ``success`` and its interval; the primary ``n_paired``, ``ratio_gmean``,
    ``ratio_low``, ``ratio_high``, ``ratio_median``, ``wins``, ``ties``, ``losses``; the censored
    ``n_both_finished``, ``censored_gmean``, ``censored_low``, ``censored_high``; and, on the paired
    episodes, ``only_it_failed`` and ``only_reference_failed``. A row whose ``ok`` is missing (an
    episode not run yet, as in a partial sweep report) counts nowhere: not as an episode, a success or
    a pair.
    """
    df = df[df[ok].notna()]
    ref = df[df[by] == reference].set_index(pair_on)
    rows = {}
    for name, g in df.groupby(by, sort=False):
        g = g.set_index(pair_on)
        both = g.index.intersection(ref.index)
        mine, theirs = g.loc[both, ok].astype(bool).to_numpy(), ref.loc[both, ok].astype(bool).to_numpy()
        primary = _ratios(g.loc[both, metric], ref.loc[both, metric])
        finished = both[mine & theirs]
        censored = _ratios(g.loc[finished, metric], ref.loc[finished, metric])
        gm, low, high = geometric_mean_ci(primary, seed)
        c_gm, c_low, c_high = geometric_mean_ci(censored, seed)
        k, n = int(g[ok].astype(bool).sum()), len(g)
        s_low, s_high = wilson(k, n)
        rows[name] = {
            "n_episodes": n, "success": k / n if n else np.nan, "success_low": s_low, "success_high": s_high,
            "n_paired": int(primary.size), "ratio_gmean": gm, "ratio_low": low, "ratio_high": high,
            "ratio_median": float(np.median(primary)) if primary.size else np.nan,
            "wins": int((primary < 1 - tie).sum()), "ties": int((np.abs(primary - 1) <= tie).sum()),
            "losses": int((primary > 1 + tie).sum()),
            "n_both_finished": int(censored.size), "censored_gmean": c_gm, "censored_low": c_low,
            "censored_high": c_high,
            "only_it_failed": int((~mine & theirs).sum()),
            "only_reference_failed": int((mine & ~theirs).sum()),
        }
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis(by)


def bound_ratios(df: pd.DataFrame, metric: str, bound: str, *, by: str = "strategy",
                 seed: int = 0) -> pd.DataFrame:
    """Per ``by``: the geometric mean of ``metric / bound`` per episode (a failed episode at the value its
    record holds) with a bootstrap 95% interval, and n, over the episodes that have a positive bound."""
    rows = {}
    for name, g in df.groupby(by, sort=False):
        ratio = _ratios(g[metric], g[bound].where(g[bound] > 0))
        gm, low, high = geometric_mean_ci(ratio, seed)
        rows[name] = {"bound_gmean": gm, "bound_low": low, "bound_high": high, "n_bounded": int(ratio.size)}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis(by)


def bound_cells(table: pd.DataFrame) -> pd.Series:
    """:func:`bound_ratios` as table cells."""
    return pd.Series({name: _ratio_cell(r.bound_gmean, r.bound_low, r.bound_high, int(r.n_bounded))
                      for name, r in table.iterrows()}, dtype=object)


def verdict(r: pd.Series, threshold: float = 1.0) -> str:
    """The verdict of one row of :func:`paired_comparison` against its reference.

    *beats it*: the primary interval lies wholly below ``threshold`` and the row's success is not lower
    on the paired episodes — it failed no more of them than the reference did (``only_it_failed ≤
    only_reference_failed``; a point rule, not a margin test, which at 20 episodes would refuse two
    rows that both finish every one). *loses*: the primary interval lies wholly above 1. Otherwise
    *no clear difference*, or *too few paired episodes* below 2.
    """
    if r.n_paired < 2:
        return TOO_FEW
    if r.ratio_high < threshold and r.only_it_failed <= r.only_reference_failed:
        return BEATS
    return LOSES if r.ratio_low > 1 else EVEN


def _ratio_cell(gmean: float, low: float, high: float, n: int) -> str:
    if n >= 2:
        return f"{gmean:.3f} [{low:.3f}, {high:.3f}] ({n})"
    return f"{gmean:.3f}, n/a (n = 1)" if n == 1 else "n/a (n = 0)"


def paired_markdown(table: pd.DataFrame, reference: str, extra: pd.DataFrame | None = None,
                    measure: str = "makespan") -> str:
    """The paired table of ``measure`` as markdown, with each row's verdict; ``extra`` adds per-strategy
    columns (e.g. makespan ÷ bound, fleet lost, controller s: numbers, or text shown as it is)."""
    head = (f"| strategy | success [95% CI] (n) | {measure} ÷ {reference}, failures at the horizon "
            "[95% CI] (n) | median | win / tie / loss | censored: both finished [95% CI] (n) | verdict |")
    extra_cols = list(extra.columns) if extra is not None else []
    lines = [head + "".join(f" {c} |" for c in extra_cols),
             "| --- " * (7 + len(extra_cols)) + "|"]
    for name, r in table.iterrows():
        n = int(r.n_episodes)
        success = f"{r.success:.0%} [{r.success_low:.0%}, {r.success_high:.0%}] ({n})"
        cells = [str(name), success, _ratio_cell(r.ratio_gmean, r.ratio_low, r.ratio_high, int(r.n_paired)),
                 f"{r.ratio_median:.3f}" if r.n_paired else "n/a",
                 f"{int(r.wins)} / {int(r.ties)} / {int(r.losses)}",
                 _ratio_cell(r.censored_gmean, r.censored_low, r.censored_high, int(r.n_both_finished)),
                 "–" if name == reference else verdict(r)]
        for c in extra_cols:
            value = extra.loc[name, c]
            cells.append(f"{value:.3g}" if isinstance(value, float | int | np.number) else str(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
