"""Paired comparison of strategies that ran on the same episodes.

Per strategy against a reference: the per-episode ratio ``metric / reference
metric`` on the episodes both finished (a failed episode is censored, not
averaged in at the horizon), summarised by its geometric mean with a seeded
bootstrap 95% interval (``scipy.stats.bootstrap``; always positive), the
median ratio and win/tie/loss counts (a tie is within ``tie`` of 1); plus the
success rate over all episodes with its Wilson interval
(``scipy.stats.binomtest``).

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


def paired_comparison(
    df: pd.DataFrame, metric: str, reference: str, *, by: str = "strategy", pair_on: str = "episode",
    ok: str = "success", tie: float = 0.01, seed: int = 0,
) -> pd.DataFrame:
    """One row per strategy (the reference included, as 1.0) indexed by ``by``; see the module docstring.

    A row whose ``ok`` is missing (an episode not run yet, as in a partial sweep report) counts
    nowhere: not as an episode, a success or a pair.
    """
    df = df[df[ok].notna()]
    ref = df[df[by] == reference].set_index(pair_on)
    rows = {}
    for name, g in df.groupby(by, sort=False):
        g = g.set_index(pair_on)
        both = g.index.intersection(ref.index)
        done = both[g.loc[both, ok].astype(bool).to_numpy() & ref.loc[both, ok].astype(bool).to_numpy()]
        ratio = (g.loc[done, metric] / ref.loc[done, metric]).to_numpy(dtype=float)
        ratio = ratio[np.isfinite(ratio) & (ratio > 0)]
        gm, low, high = geometric_mean_ci(ratio, seed)
        k, n = int(g[ok].astype(bool).sum()), len(g)
        s_low, s_high = wilson(k, n)
        rows[name] = {
            "n_episodes": n, "success": k / n if n else np.nan, "success_low": s_low, "success_high": s_high,
            "n_paired": int(ratio.size), "ratio_gmean": gm, "ratio_low": low, "ratio_high": high,
            "ratio_median": float(np.median(ratio)) if ratio.size else np.nan,
            "wins": int((ratio < 1 - tie).sum()), "ties": int((np.abs(ratio - 1) <= tie).sum()),
            "losses": int((ratio > 1 + tie).sum()),
        }
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis(by)


def paired_markdown(table: pd.DataFrame, reference: str, extra: pd.DataFrame | None = None) -> str:
    """The paired table as markdown; ``extra`` adds per-strategy columns (e.g. fleet lost, controller s)."""
    head = (f"| strategy | success [95% CI] (n) | makespan ÷ {reference}, geometric mean [95% CI] (n paired) "
            "| median ratio | win / tie / loss |")
    extra_cols = list(extra.columns) if extra is not None else []
    lines = [head + "".join(f" {c} |" for c in extra_cols),
             "| --- " * (5 + len(extra_cols)) + "|"]
    for name, r in table.iterrows():
        n, n_paired = int(r.n_episodes), int(r.n_paired)
        success = f"{r.success:.0%} [{r.success_low:.0%}, {r.success_high:.0%}] ({n})"
        if n_paired >= 2:
            ratio = f"{r.ratio_gmean:.3f} [{r.ratio_low:.3f}, {r.ratio_high:.3f}] ({n_paired})"
        elif n_paired == 1:
            ratio = f"{r.ratio_gmean:.3f}, n/a (n = 1)"
        else:
            ratio = "n/a (n = 0)"
        median = f"{r.ratio_median:.3f}" if n_paired else "n/a"
        cells = [str(name), success, ratio, median, f"{int(r.wins)} / {int(r.ties)} / {int(r.losses)}"]
        cells += [f"{extra.loc[name, c]:.3g}" for c in extra_cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
