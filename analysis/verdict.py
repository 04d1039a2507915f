"""The verdict a SUMO run's report opens with: who is best against each reference strategy, by how
much, who failed how often, and a compact table of what a traffic engineer reads first.

:func:`verdict` takes a run's ``episodes`` records and the measure: ``makespan_s``, or
``completion_mean_s`` for a run whose tasks arrive. Every figure follows one rule: a failed episode
(tasks left) counts at the horizon, as the records hold it, and an episode that crashed (a non-empty
``error``) counts in none. The paired measure is the primary one of
:func:`~pgmarl_sumo.analysis.paired.paired_comparison` over the episodes both strategies ran;
"beats" needs its whole interval below 1 and a success rate not lower. Intervals follow
:mod:`pgmarl_sumo.analysis.stats` (none below :data:`~pgmarl_sumo.analysis.stats.MIN_N` episodes).
``docs/outputs.md`` ("Reading the report") explains each column.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .markdown import INTERVAL_NOTE, interval, table
from .paired import paired_comparison
from .stats import MIN_N, as_bool, is_failed, rate_interval

__all__ = ["REFERENCES", "Verdict", "verdict"]

REFERENCES: tuple[str, ...] = ("hungarian-bfs-replan", "nexthop")
"""The strategies every other one is measured against, when the run has them."""
MEASURES = {"makespan_s": "makespan", "completion_mean_s": "mean completion"}
"""The measures a verdict may be taken by, and their words."""
_SAME = 1e-9


@dataclass(frozen=True)
class Against:
    """The best strategy (or strategies, when tied) against one reference."""

    reference: str
    best: tuple[str, ...]
    ratio: float
    low: float
    high: float
    n_paired: int
    beats: bool
    success_lower: bool

    def ratio_text(self) -> str:
        return _ratio(self.ratio, self.low, self.high, self.n_paired)

    def outcome(self) -> str:
        """The verdict in a few words."""
        if self.beats:
            return "beats it (interval below 1, success not lower)"
        if self.n_paired < MIN_N:
            return f"too few paired episodes ({self.n_paired}) for a verdict"
        reasons = [*(["the interval reaches 1"] if not self.high < 1 else []),
                   *(["its success rate is lower"] if self.success_lower else [])]
        return "not shown to beat it: " + " and ".join(reasons)


@dataclass(frozen=True)
class Verdict:
    """What :func:`verdict` found: one :class:`Against` per reference the run has, the failures per
    strategy, and the compact table (formatted cells)."""

    against: tuple[Against, ...]
    failed: dict[str, tuple[int, int, int]]
    """Per strategy: (episodes that failed, episodes run, episodes crashed)."""
    table: pd.DataFrame
    horizon_s: float
    measure: str = "makespan"
    """The measure's words (:data:`MEASURES`)."""

    def _count(self, name: str) -> str:
        failed, ran, crashed = self.failed[name]
        return f"`{name}` {failed}/{ran}" + (f" (+{crashed} crashed)" if crashed else "")

    def sentences(self) -> list[str]:
        """One markdown sentence per reference: the best, by how much, the verdict, who failed."""
        out = []
        for a in self.against:
            head = f"**Against `{a.reference}`:** "
            if not a.best:
                out.append(head + "no other strategy ran on the same episodes.")
                continue
            who = " and ".join(f"`{b}`" for b in a.best)
            over = f"geometric mean over {a.n_paired} paired episodes"
            failures = ", ".join(self._count(n) for n in (*a.best, a.reference))
            if a.ratio < 1:
                found = (f"{who} {'tie as' if len(a.best) > 1 else 'is'} best, {self.measure} "
                         f"×{a.ratio_text()} of the reference's ({100 * (1 - a.ratio):.0f}% shorter; "
                         f"{over}): {a.outcome()}.")
            else:
                found = (f"no strategy was faster; the closest, {who}, took ×{a.ratio_text()} its "
                         f"{self.measure} ({over}).")
            out.append(f"{head}{found} Failed episodes: {failures}.")
        return out

    def failures(self) -> str:
        """Who failed how often, in one line."""
        bad = [self._count(n) for n, (f, _, c) in self.failed.items() if f or c]
        return "Failed episodes: " + (", ".join(bad) if bad else "none") + "."

    def rule(self) -> str:
        """The one rule for failed episodes, stated once."""
        left = ("counts at the horizon" if self.measure == "makespan"
                else "counts its tasks left at the horizon")
        return (f"A failed episode (tasks left at the horizon) {left}, {self.horizon_s:g} s, in every "
                f"{self.measure} figure of this report unless a table says 'both finished'; a crashed "
                "episode (an error) counts in none and is listed under the failed episodes. ÷ X: the "
                f"geometric mean of the per-episode {self.measure} ratio to X over the episodes both ran, "
                f"with a 95% bootstrap interval. {INTERVAL_NOTE}")

    def markdown(self) -> str:
        """The verdict as markdown: the sentences, the failures, the table and the rule."""
        return "\n\n".join(["\n".join(f"- {s}" for s in [*self.sentences(), self.failures()]),
                            table(self.table), self.rule()])

    def headline(self) -> list[str]:
        """Two plain lines for the end of a run: the best against the first reference, the failures."""
        if not self.against:
            first = f"no reference strategy ({', '.join(REFERENCES)}) in this run"
        else:
            a = self.against[0]
            best, over = " and ".join(a.best), f"over {a.n_paired} paired episode(s)"
            if not a.best:
                first = f"against {a.reference}: no other strategy ran on the same episodes"
            elif a.ratio >= 1:
                first = f"against {a.reference}: none faster; the closest, {best}, x{a.ratio_text()} {over}"
            else:
                first = (f"best against {a.reference}: {best}, {self.measure} x{a.ratio_text()} "
                         f"({100 * (1 - a.ratio):.0f}% shorter) {over}; {a.outcome()}")
        return [first, self.failures().replace("`", "")]


def _ratio(value: float, low: float, high: float, n: int) -> str:
    """A paired ratio and its interval, none below :data:`MIN_N` pairs (the paired functions give
    one from two)."""
    return interval(value, *((low, high) if n >= MIN_N else (np.nan, np.nan)), n, ".3f")


def _number(value: float, fmt: str) -> str:
    return "n/a" if np.isnan(value) else format(value, fmt)


def verdict(episodes: pd.DataFrame, *, horizon_s: float, references: tuple[str, ...] = REFERENCES,
            seed: int = 0, metric: str = "makespan_s") -> Verdict:
    """The verdict of a run's ``episodes`` by ``metric`` (one of :data:`MEASURES`; see the module
    docstring); ``seed`` seeds the bootstrap."""
    measure = MEASURES[metric]
    crashed = is_failed(episodes)
    ran = episodes[~crashed].assign(success=lambda d: as_bool(d["success"]), _ran=True)
    names = list(episodes["strategy"].drop_duplicates())
    refs = [r for r in references if r in set(ran["strategy"])]
    paired = {r: paired_comparison(ran, metric, r, ok="_ran", seed=seed) for r in refs}
    groups = {n: ran[ran["strategy"] == n] for n in names}
    rate = {n: g["success"].mean() if len(g) else np.nan for n, g in groups.items()}
    failed = {n: (int((~g["success"]).sum()), len(g), int((crashed & (episodes["strategy"] == n)).sum()))
              for n, g in groups.items()}

    against = []
    for r in refs:
        t = paired[r].drop(index=r)
        t = t[np.isfinite(t["ratio_gmean"].astype(float))]
        if t.empty:
            against.append(Against(r, (), np.nan, np.nan, np.nan, 0, False, False))
            continue
        best = t[t["ratio_gmean"] <= t["ratio_gmean"].min() + _SAME]
        row = best.iloc[0]
        lower = any(rate[b] < rate[r] for b in best.index)
        beats = bool(int(row.n_paired) >= MIN_N and row.ratio_high < 1 and not lower)
        against.append(Against(r, tuple(best.index), float(row.ratio_gmean), float(row.ratio_low),
                               float(row.ratio_high), int(row.n_paired), beats, lower))

    rows = []
    for n, g in groups.items():
        m = len(g)
        k = int(g["success"].sum())
        low, high = rate_interval(k, m)
        crashes = f" +{failed[n][2]} crashed" if failed[n][2] else ""
        cells = {"strategy": n, "n": m,
                 "success [95% CI]": interval(k / m if m else np.nan, low, high, m, ".0%"),
                 "failed": f"{failed[n][0]}/{m}{crashes}",
                 f"{measure} median (s)": _number(g[metric].median(), ".0f")}
        for r in refs:
            p = paired[r].loc[n] if n in paired[r].index else None
            cells[f"{measure} ÷ {r} [95% CI]"] = (
                "1 (reference)" if n == r else "n/a" if p is None else
                _ratio(p.ratio_gmean, p.ratio_low, p.ratio_high, int(p.n_paired)))
        cells["tasks done"] = f"{int(g['tasks_done'].sum())}/{int(g['n_tasks'].sum())}" if m else "n/a"
        cells["fleet lost / episode"] = _number(g["fleet_lost"].mean(), ".2g")
        cells["background time loss / episode (s)"] = _number(g["background_time_loss_s"].mean(), ",.0f")
        rows.append(cells)
    return Verdict(tuple(against), failed, pd.DataFrame(rows), float(horizon_s), measure)
