"""Figures of the paper (2–6), the SUMO episodes, the road network and ablations.

Each function returns a :class:`matplotlib.figure.Figure` built without pyplot,
so nothing touches global state or needs a display; the caller saves it
(``fig.savefig(path)``). Failed runs (non-empty ``error``) are left out of
every plot.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .labels import metric_label, strategy_colors, strategy_label
from .stats import is_failed, training_curve

__all__ = [
    "ablation_bars",
    "collisions_box",
    "compute_time",
    "episode_boxes",
    "network_map",
    "steps_box",
    "training_collisions",
    "training_steps",
]

# Bars switch to a log axis when the tallest is this many times the shortest.
LOG_SPREAD = 100.0


def _training_figure(
    train_log: pd.DataFrame, metric: str, title: str, window: int
) -> Figure:
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    variants = (
        list(train_log["variant"].drop_duplicates()) if "variant" in train_log.columns else [None]
    )
    for i, variant in enumerate(variants):
        part = train_log if variant is None else train_log[train_log["variant"] == variant]
        color = f"C{i}"
        prefix = "" if variant is None else f"{variant}: "
        raw = part.groupby("episode", sort=True)[metric].mean()
        curves = training_curve(part, metric, window)
        n_seeds = curves.shape[1]
        raw_label = "per episode" + (f" (mean of {n_seeds} seeds)" if n_seeds > 1 else "")
        ax.plot(raw.index, raw.to_numpy(), color=color, alpha=0.2, lw=0.7,
                label=prefix + raw_label)
        ax.plot(curves.index, curves.mean(axis=1).to_numpy(), color=color, lw=2,
                label=f"{prefix}rolling mean over {window} episodes")
        if n_seeds > 1:
            ax.fill_between(curves.index, curves.min(axis=1).to_numpy(),
                            curves.max(axis=1).to_numpy(), color=color, alpha=0.25, lw=0,
                            label=f"{prefix}range across {n_seeds} training seeds")
    ax.set_xlabel("Training episode")
    ax.set_ylabel(metric_label(metric))
    ax.set_title(title)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return fig


def training_steps(train_log: pd.DataFrame, window: int = 100) -> Figure:
    """Figure 2: total steps per training episode, raw (faint) and as a rolling mean.

    With a ``seed`` column the line is the mean of the per-seed rolling means
    and the band their range; a ``variant`` column gives one colour per variant.
    """
    return _training_figure(
        train_log, "total_steps", "PG-MARL training: total steps per episode", window
    )


def training_collisions(train_log: pd.DataFrame, window: int = 100) -> Figure:
    """Figure 3: collisions per training episode, drawn as :func:`training_steps`."""
    return _training_figure(
        train_log, "collisions", "PG-MARL training: collisions per episode", window
    )


def _strategy_boxes(ax: Axes, df: pd.DataFrame, metric: str) -> None:
    """Box per strategy (order of appearance), mean as a white diamond, Tukey outliers."""
    ok = df[~is_failed(df)]
    names = list(ok["strategy"].drop_duplicates())
    data = [ok.loc[ok["strategy"] == s, metric].dropna().to_numpy(dtype=float) for s in names]
    parts = ax.boxplot(
        data,
        patch_artist=True,
        showmeans=True,
        widths=0.6,
        tick_labels=[
            f"{strategy_label(s)}\n(n={x.size})" for s, x in zip(names, data, strict=True)
        ],
        medianprops={"color": "black"},
        meanprops={"marker": "D", "markerfacecolor": "white", "markeredgecolor": "black"},
    )
    colors = strategy_colors(names)
    for box, name in zip(parts["boxes"], names, strict=True):
        box.set_facecolor(colors[name])
        box.set_alpha(0.6)
    ax.set_ylabel(metric_label(metric))
    ax.grid(axis="y", alpha=0.3)


def _box_figure(df: pd.DataFrame, metric: str, title: str) -> Figure:
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    _strategy_boxes(ax, df, metric)
    ax.set_title(title)
    ax.set_xlabel("Strategy (box: quartiles, line: median, diamond: mean)")
    return fig


def steps_box(eval: pd.DataFrame) -> Figure:
    """Figure 4: box plot of total steps per test iteration, one box per strategy."""
    return _box_figure(eval, "total_steps", "Operational efficiency: total steps per test episode")


def collisions_box(eval: pd.DataFrame) -> Figure:
    """Figure 6: box plot of collisions per test iteration, one box per strategy."""
    return _box_figure(eval, "collisions", "Safety: collisions per test episode")


def episode_boxes(
    episodes: pd.DataFrame,
    metrics: Sequence[str] = ("makespan_s", "distance_m", "conflicts"),
) -> Figure:
    """SUMO episodes: one panel per metric, one box per strategy; failed episodes excluded
    (their number is given in the title)."""
    n_failed = int(is_failed(episodes).sum())
    fig = Figure(figsize=(4.2 * len(metrics), 4.5), layout="constrained")
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    for ax, metric in zip(axes, metrics, strict=True):
        _strategy_boxes(ax, episodes, metric)
        ax.set_title(metric_label(metric))
    suffix = f" ({n_failed} failed episode(s) excluded)" if n_failed else ""
    fig.suptitle("SUMO episodes per strategy" + suffix)
    return fig


def compute_time(timing: pd.DataFrame) -> Figure:
    """Figure 5: wall-clock time per strategy, execution and training as separate bars.

    Rows are summed per strategy and phase. Execution bars are annotated with
    the time per decision; the axis is logarithmic when the bars span more
    than ``LOG_SPREAD``×.
    """
    totals = timing.groupby(["strategy", "phase"], sort=False)[["seconds", "decisions"]].sum()
    names = list(timing["strategy"].drop_duplicates())
    colors = strategy_colors(names)
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.add_subplot()
    width = 0.38
    heights = []
    for i, name in enumerate(names):
        phases = [p for p in ("exec", "train") if (name, p) in totals.index]
        offsets = [0.0] if len(phases) == 1 else [-width / 2, width / 2]
        for phase, offset in zip(phases, offsets, strict=True):
            seconds, decisions = totals.loc[(name, phase)]
            heights.append(seconds)
            bar = ax.bar(i + offset, seconds, width, color=colors[name],
                         alpha=1.0 if phase == "exec" else 0.45,
                         hatch=None if phase == "exec" else "//", edgecolor="black")
            if phase == "exec" and decisions > 0:
                ax.bar_label(bar, labels=[f"{1000 * seconds / decisions:.3g} ms\nper decision"],
                             fontsize="small", padding=2)
    positive = [h for h in heights if h > 0]
    log = bool(positive) and max(positive) / min(positive) > LOG_SPREAD
    if log:
        ax.set_yscale("log")
    ax.margins(y=0.25)
    ax.set_xticks(range(len(names)), [strategy_label(s) for s in names])
    ax.set_xlabel("Strategy")
    ax.set_ylabel("Wall-clock time (s)" + (", log scale" if log else ""))
    ax.set_title("Computational cost: execution over all test episodes, and training")
    ax.legend(handles=[Patch(facecolor="grey", edgecolor="black", label="execution (testing)"),
                       Patch(facecolor="grey", alpha=0.45, hatch="//", edgecolor="black",
                             label="training")], loc="upper left")
    ax.grid(axis="y", alpha=0.3)
    return fig


def network_map(
    edges: pd.DataFrame,
    closed: Iterable[str],
    depots: pd.DataFrame,
    tasks: pd.DataFrame,
    title: str = "Road network",
) -> Figure:
    """Road network with closed edges thick red, depots as squares and tasks as stars.

    ``edges`` has one row per straight segment (edge, x0, y0, x1, y1; several
    rows per edge allowed); ``depots`` and ``tasks`` have x, y and optionally a
    ``label`` written next to each marker. Axes keep equal aspect.
    """
    closed = set(closed)
    is_closed = edges["edge"].isin(closed).to_numpy()
    segments = edges[["x0", "y0", "x1", "y1"]].to_numpy(dtype=float).reshape(-1, 2, 2)
    fig = Figure(figsize=(7, 7), layout="constrained")
    ax = fig.add_subplot()
    ax.add_collection(LineCollection(segments[~is_closed], colors="0.55", linewidths=1.0))
    ax.add_collection(LineCollection(segments[is_closed], colors="red", linewidths=3.5, zorder=3))
    markers = ((depots, "s", "tab:blue", 70), (tasks, "*", "tab:orange", 160))
    for points, marker, color, size in markers:
        ax.scatter(points["x"], points["y"], marker=marker, s=size, c=color, edgecolors="black",
                   zorder=4)
        if "label" in points.columns:
            for x, y, text in points[["x", "y", "label"]].itertuples(index=False):
                ax.annotate(str(text), (x, y), xytext=(4, 4), textcoords="offset points",
                            fontsize="small", zorder=5)
    n_closed = int(edges.loc[is_closed, "edge"].nunique())
    ax.legend(handles=[
        Line2D([], [], color="0.55", lw=1.0, label="open road"),
        Line2D([], [], color="red", lw=3.5, label=f"closed road ({n_closed} edges)"),
        Line2D([], [], ls="", marker="s", ms=8, mfc="tab:blue", mec="black",
               label=f"depot ({len(depots)})"),
        Line2D([], [], ls="", marker="*", ms=12, mfc="tab:orange", mec="black",
               label=f"inspection task ({len(tasks)})"),
    ], loc="best", fontsize="small")
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    return fig


def ablation_bars(
    table: pd.DataFrame,
    metric: str,
    variant_col: str = "variant",
    title: str | None = None,
    stat: str = "mean",
) -> Figure:
    """``stat`` ("mean", or "iqm" for a :func:`~analysis.stats.seed_level` table) of
    ``metric`` per variant with its confidence interval as error bars.

    ``table`` is a :func:`~analysis.stats.describe` or
    :func:`~analysis.stats.seed_level` result grouped by ``variant_col``; rows
    are filtered to ``metric`` and must then be one per variant. Each bar is
    labelled with its n (seeds, for ``seed_level``); a bar without an interval
    (n = 1) has no error bar.
    """
    rows = table[table["metric"] == metric] if "metric" in table.columns else table
    if rows[variant_col].duplicated().any():
        raise ValueError(f"expected one row per {variant_col!r} for metric {metric!r}")
    if rows.empty:
        raise ValueError(f"no rows for metric {metric!r}")
    prefix = "" if stat == "mean" else f"{stat}_"
    mean = rows[stat].to_numpy(dtype=float)
    errors = np.nan_to_num(np.vstack([mean - rows[f"{prefix}ci_low"].to_numpy(dtype=float),
                                      rows[f"{prefix}ci_high"].to_numpy(dtype=float) - mean]))
    fig = Figure(figsize=(max(5.0, 1.1 * len(rows) + 2), 4.5), layout="constrained")
    ax = fig.add_subplot()
    x = np.arange(len(rows))
    bars = ax.bar(x, mean, 0.6, yerr=errors, capsize=5, color=[f"C{i}" for i in range(len(rows))],
                  alpha=0.8, edgecolor="black")
    ax.bar_label(bars, labels=[f"n={n}" for n in rows["n"]], label_type="center",
                 fontsize="small")
    ax.set_xticks(x, [str(v) for v in rows[variant_col]])
    ax.set_xlabel(variant_col.replace("_", " ").capitalize())
    name = "mean" if stat == "mean" else "interquartile mean"
    ax.set_ylabel(f"{metric_label(metric)} ({name}, 95% CI error bars)")
    ax.set_title(title or f"Ablation: {metric_label(metric)}")
    ax.grid(axis="y", alpha=0.3)
    return fig
