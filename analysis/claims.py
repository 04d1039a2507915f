"""Check the paper's claims (Sections 3.2–3.4) against a run's records.

Every verdict is computed from the data; a claim whose strategy is missing is
reported as not checked. Only the paper's strategies (``greedy``,
``hungarian-bfs``, ``pgmarl``) take part; failed runs (non-empty ``error``) are left
out, unsuccessful test episodes kept, as in the paper's box plots. How each of the
paper's words is made measurable — (a) lowest total steps … (h) training
convergence — is the claims table below (``_CLAIMS``) with the thresholds its verdict
functions apply, and ``docs/grid.md`` in words.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .labels import duration, strategy_label
from .markdown import interval
from .stats import as_bool, is_failed, ratio_to, training_curve

__all__ = ["check_claims", "paper_claims"]

PAPER_STRATEGIES = ("greedy", "hungarian-bfs", "pgmarl")
AGREES, DISAGREES, UNCHECKED = "agrees", "disagrees", "could not be checked"

GREEDY, HBFS, PGMARL = PAPER_STRATEGIES


@dataclass(frozen=True)
class _Run:
    """The records a claim reads, already filtered, plus the thresholds."""

    eval: pd.DataFrame
    train_log: pd.DataFrame | None
    timing: pd.DataFrame | None
    steps_tolerance: float
    near_zero: float
    window: int
    low_range: float

    def values(self, strategy: str, metric: str) -> np.ndarray:
        rows = self.eval[self.eval["strategy"] == strategy]
        return rows[metric].dropna().to_numpy(dtype=float)

    @property
    def present(self) -> list[str]:
        return [s for s in PAPER_STRATEGIES if (self.eval["strategy"] == s).any()]


Verdict = tuple[str, str]


def _num(x: float) -> str:
    if float(x).is_integer():
        return str(int(x))
    return f"{x:.2f}" if abs(x) < 10 else f"{x:.1f}"


def _name(strategy: str) -> str:
    return strategy_label(strategy)


def _missing(
    run: _Run, needed: tuple[str, ...], present: list[str] | None = None
) -> Verdict | None:
    have = run.present if present is None else present
    lacking = [s for s in needed if s not in have]
    if not lacking:
        return None
    return UNCHECKED, f"needs {', '.join(_name(s) for s in lacking)}, absent from this run"


def _means(run: _Run, metric: str) -> dict[str, float]:
    return {s: float(np.mean(run.values(s, metric))) for s in run.present}


def _listing(values: dict[str, float], unit: str = "") -> str:
    return ", ".join(f"{_name(s)} {_num(v)}{unit}" for s, v in values.items())


def _lowest_steps(run: _Run) -> Verdict:
    if len(run.present) < 2 or HBFS not in run.present:
        return UNCHECKED, "needs Auction+BFS and another of the paper's strategies"
    means = _means(run, "total_steps")
    lowest = means[HBFS] <= min(means.values())
    return (AGREES if lowest else DISAGREES), f"mean total steps: {_listing(means)}"


def _median_ratio(run: _Run) -> Verdict:
    if (missing := _missing(run, (PGMARL, HBFS))) is not None:
        return missing
    pg = np.median(run.values(PGMARL, "total_steps"))
    hb = np.median(run.values(HBFS, "total_steps"))
    ratio = pg / hb if hb else np.nan
    pair_on = [c for c in ("seed", "iteration") if c in run.eval.columns] or None
    paired = ratio_to(run.eval, "strategy", "total_steps", HBFS, pair_on=pair_on).set_index(
        "strategy"
    )
    evidence = (
        f"median total steps PG-MARL {_num(pg)} vs Auction+BFS {_num(hb)}: ratio {ratio:.3f} "
        f"(slightly = 1 to {run.steps_tolerance:g}); ratio of means"
        f"{' paired on ' + ' and '.join(pair_on) if pair_on else ''} "
        + interval(paired.at[PGMARL, "ratio"], paired.at[PGMARL, "ci_low"],
                   paired.at[PGMARL, "ci_high"], paired.at[PGMARL, "n"], ".3f")
        + f" (95% bootstrap CI, n = {paired.at[PGMARL, 'n']})"
    )
    if ratio < 1:
        evidence += "; PG-MARL's median is below Auction+BFS's"
    return (AGREES if 1 <= ratio <= run.steps_tolerance else DISAGREES), evidence


def _concentrated(run: _Run) -> Verdict:
    if (missing := _missing(run, (PGMARL, GREEDY))) is not None:
        return missing
    quartiles = {s: np.percentile(run.values(s, "total_steps"), [25, 75]) for s in (PGMARL, GREEDY)}
    iqr = {s: q[1] - q[0] for s, q in quartiles.items()}
    evidence = "; ".join(
        f"{_name(s)} IQR {_num(iqr[s])} ({_num(q[0])}–{_num(q[1])})" for s, q in quartiles.items()
    )
    return (AGREES if iqr[PGMARL] < iqr[GREEDY] else DISAGREES), f"total steps: {evidence}"


def _exec_time(run: _Run) -> Verdict:
    if run.timing is None:
        return UNCHECKED, "no timing records"
    ex = run.timing[run.timing["phase"] == "exec"]
    sums = ex.groupby("strategy", sort=False)[["seconds", "decisions"]].sum()
    present = [s for s in PAPER_STRATEGIES if s in sums.index]
    if (missing := _missing(run, (GREEDY, PGMARL), present)) is not None:
        return missing
    seconds = sums.loc[present, "seconds"]
    parts = []
    for s in present:
        decisions = sums.at[s, "decisions"]
        per = f", {duration(seconds[s] / decisions)}/decision" if decisions > 0 else ""
        parts.append(f"{_name(s)} {duration(seconds[s])}{per}")
    ok = seconds.idxmin() == GREEDY and seconds.idxmax() == PGMARL
    evidence = "execution time over all test episodes: " + "; ".join(parts)
    return (AGREES if ok else DISAGREES), evidence


def _most_collisions(run: _Run) -> Verdict:
    if len(run.present) < 2 or GREEDY not in run.present:
        return UNCHECKED, "needs Greedy and another of the paper's strategies"
    means = _means(run, "collisions")
    others = [v for s, v in means.items() if s != GREEDY]
    ok = means[GREEDY] > max(others)
    return (AGREES if ok else DISAGREES), f"mean collisions per episode: {_listing(means)}"


def _hbfs_outliers(run: _Run) -> Verdict:
    if (missing := _missing(run, (HBFS, GREEDY))) is not None:
        return missing
    hb, gr = run.values(HBFS, "collisions"), run.values(GREEDY, "collisions")
    fewer = hb.mean() < gr.mean()
    q1, q3 = np.percentile(hb, [25, 75])
    fence = q3 + 1.5 * (q3 - q1)
    outliers = hb[hb > fence]
    in_range = outliers.size >= 2 and outliers.min() >= 3 and outliers.max() <= 10
    spread = (
        f" with {_num(outliers.min())}–{_num(outliers.max())} collisions" if outliers.size else ""
    )
    evidence = (
        f"mean collisions Auction+BFS {_num(hb.mean())} vs Greedy {_num(gr.mean())} "
        f"({'fewer' if fewer else 'not fewer'}); {outliers.size} outlier episode(s) above the "
        f"box-plot fence q3 + 1.5·IQR = {_num(fence)}{spread} "
        f"({'as' if in_range else 'not as'} the paper's several outliers of 3–10)"
    )
    return (AGREES if fewer and in_range else DISAGREES), evidence


def _near_zero(run: _Run) -> Verdict:
    if (missing := _missing(run, (PGMARL,))) is not None:
        return missing
    x = run.values(PGMARL, "collisions")
    std = f", std {_num(x.std(ddof=1))}" if x.size > 1 else ""
    evidence = (
        f"PG-MARL mean {_num(x.mean())} collisions per test episode (near zero = at most "
        f"{run.near_zero:g}){std}, max {_num(x.max())}, zero in {int((x == 0).sum())} of {x.size}"
    )
    return (AGREES if x.mean() <= run.near_zero else DISAGREES), evidence


def _checkpoints(run: _Run) -> tuple[pd.Series, pd.Series, int, int] | str:
    """Mean rolling curves of steps and collisions and the positions of 40% / 60% of training."""
    log = run.train_log
    if log is None or log.empty:
        return "no training log"
    steps = training_curve(log, "total_steps", run.window).mean(axis=1)
    collisions = training_curve(log, "collisions", run.window).mean(axis=1)
    n = len(steps)
    if n < 5:
        return f"training log has only {n} episodes"
    return steps, collisions, max(0, int(0.4 * n) - 1), max(0, int(0.6 * n) - 1)


def _checkpoint_note(curve: pd.Series, at: int) -> str:
    return f"episode {curve.index[at]} ({(at + 1) / len(curve):.0%} of training)"


def _training_steps(run: _Run) -> Verdict:
    found = _checkpoints(run)
    if isinstance(found, str):
        return UNCHECKED, found
    steps, _, low_at, _ = found
    first = min(run.window, len(steps)) - 1
    start, at_low, final = steps.iloc[first], steps.iloc[low_at], steps.iloc[-1]
    ok = at_low <= run.low_range * final and at_low * run.low_range <= start
    evidence = (
        f"rolling mean over {run.window} episodes of total steps: {_num(start)} at episode "
        f"{steps.index[first]}, {_num(at_low)} at {_checkpoint_note(steps, low_at)}, "
        f"{_num(final)} at the end (episode {steps.index[-1]}); dropped to a low range = at "
        f"most {run.low_range:g}× the final level and {run.low_range:g}× below the first"
    )
    return (AGREES if ok else DISAGREES), evidence


def _training_collisions(run: _Run) -> Verdict:
    found = _checkpoints(run)
    if isinstance(found, str):
        return UNCHECKED, found
    _, coll, low_at, stable_at = found
    at_low, after = coll.iloc[low_at], coll.iloc[stable_at:].max()
    ok = at_low < 10 and after < 10
    evidence = (
        f"rolling mean over {run.window} episodes of collisions: {_num(at_low)} at "
        f"{_checkpoint_note(coll, low_at)}, at most {_num(after)} from "
        f"{_checkpoint_note(coll, stable_at)} on, {_num(coll.iloc[-1])} at the end"
    )
    return (AGREES if ok else DISAGREES), evidence


_CLAIMS: tuple[tuple[str, str, Callable[[_Run], Verdict]], ...] = (
    ("a", "Auction+BFS has the lowest total steps", _lowest_steps),
    ("b", "PG-MARL's median total steps are only slightly above Auction+BFS's", _median_ratio),
    ("c", "PG-MARL's total steps are more concentrated (smaller box) than Greedy's",
     _concentrated),
    ("d", "Greedy has the lowest execution time and PG-MARL the longest", _exec_time),
    ("e", "Greedy has the most collisions", _most_collisions),
    ("f", "Auction+BFS has fewer collisions than Greedy but outliers of 3–10 per episode",
     _hbfs_outliers),
    ("g", "PG-MARL has near-zero collisions", _near_zero),
    ("h1", "Training: total steps drop to a low range by episode 1000 (40% of training)",
     _training_steps),
    ("h2", "Training: collisions are single-digit by episode 1000 and stay low after 1500 "
     "(40% and 60% of training)", _training_collisions),
)


def _pick_variant(df: pd.DataFrame | None, variant: str | None) -> pd.DataFrame | None:
    """Rows of one variant (plus rows without a variant, such as the baselines)."""
    if df is None or "variant" not in df.columns:
        return df
    blank = df["variant"].isna() | (df["variant"].astype(str).str.strip() == "")
    if variant is None:
        found = list(df.loc[~blank, "variant"].drop_duplicates())
        if len(found) > 1:
            raise ValueError(f"records hold several variants {found}; choose one with variant=")
        return df
    return df[blank | (df["variant"] == variant)]


def check_claims(
    eval: pd.DataFrame,
    train_log: pd.DataFrame | None,
    timing: pd.DataFrame | None,
    *,
    variant: str | None = None,
    steps_tolerance: float = 1.15,
    near_zero: float = 0.5,
    window: int = 100,
    low_range: float = 1.25,
) -> pd.DataFrame:
    """One row per paper claim: claim id, statement, verdict ("agrees", "disagrees" or
    "could not be checked") and the measured evidence.

    The thresholds are the module docstring's. Records carrying several
    ``variant`` values need ``variant`` to pick one (rows without a variant
    are kept); otherwise ``ValueError``.
    """
    ev = _pick_variant(eval, variant)
    ev = ev[~is_failed(ev) & ev["strategy"].isin(PAPER_STRATEGIES)]
    run = _Run(ev, _pick_variant(train_log, variant), _pick_variant(timing, variant),
               steps_tolerance, near_zero, window, low_range)
    rows = [(cid, text, *check(run)) for cid, text, check in _CLAIMS]
    return pd.DataFrame(rows, columns=["claim", "statement", "verdict", "evidence"])


def paper_claims(
    eval: pd.DataFrame,
    train_log: pd.DataFrame | None,
    timing: pd.DataFrame | None,
    *,
    variant: str | None = None,
    steps_tolerance: float = 1.15,
    near_zero: float = 0.5,
    window: int = 100,
    low_range: float = 1.25,
) -> str:
    """The paper's claims as markdown bullets, each with this run's verdict and numbers
    (see :func:`check_claims` for the arguments)."""
    checked = check_claims(
        eval, train_log, timing, variant=variant, steps_tolerance=steps_tolerance,
        near_zero=near_zero, window=window, low_range=low_range,
    )
    eval = _pick_variant(eval, variant)
    valid = eval[~is_failed(eval) & eval["strategy"].isin(PAPER_STRATEGIES)]
    counts = [
        f"{_name(s)} {len(g)} ({int(as_bool(g['success']).sum())} completed every task)"
        for s, g in valid.groupby("strategy", sort=False)
    ]
    lines = [
        "**This run against the paper's claims.** Test episodes per strategy: "
        + ("; ".join(counts) if counts else "none of the paper's strategies")
        + ". Verdicts are computed from these records; the thresholds are stated in each line.",
        "",
    ]
    for row in checked.itertuples(index=False):
        lines.append(f"- ({row.claim}) {row.statement} — **{row.verdict}**: {row.evidence}.")
    return "\n".join(lines)
