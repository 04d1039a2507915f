"""Figures of the paper (2–6), the SUMO episodes, the road network and ablations.

Each function returns a :class:`matplotlib.figure.Figure` built without pyplot,
so nothing touches global state or needs a display; the caller saves it
(``fig.savefig(path)``). Failed runs (non-empty ``error``) are left out of
every plot.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from .labels import duration, metric_label, strategy_colors, strategy_label
from .stats import is_failed, training_curve

__all__ = [
    "ablation_bars",
    "closure_frame",
    "closure_style",
    "closure_timeline",
    "collisions_box",
    "compute_time",
    "episode_boxes",
    "fleet_frame",
    "network_map",
    "routes_map",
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


def _strategy_boxes(ax: Axes, df: pd.DataFrame, metric: str, *, label=strategy_label,
                    horizontal: bool = False) -> None:
    """Box per strategy (order of appearance), mean as a white diamond, Tukey outliers; ``label``
    names the boxes, ``horizontal`` lays them out as rows (names on the y axis, never overlapping)."""
    ok = df[~is_failed(df)]
    names = list(ok["strategy"].drop_duplicates())
    data = [ok.loc[ok["strategy"] == s, metric].dropna().to_numpy(dtype=float) for s in names]
    gap = " " if horizontal else "\n"
    labels = [f"{label(s)}{gap}(n={x.size})" for s, x in zip(names, data, strict=True)]
    parts = ax.boxplot(
        data,
        patch_artist=True,
        showmeans=True,
        widths=0.6,
        orientation="horizontal" if horizontal else "vertical",
        tick_labels=None if horizontal else labels,
        manage_ticks=not horizontal,
        medianprops={"color": "black"},
        meanprops={"marker": "D", "markerfacecolor": "white", "markeredgecolor": "black"},
    )
    colors = strategy_colors(names)
    for box, name in zip(parts["boxes"], names, strict=True):
        box.set_facecolor(colors[name])
        box.set_alpha(0.6)
    if horizontal:  # ticks set once, not once per panel of a shared axis
        ax.set_yticks(range(1, len(names) + 1), labels)
        ax.set_ylim(len(names) + 0.5, 0.5)  # first strategy on top, as in the tables
        ax.set_xlabel(metric_label(metric))
        ax.grid(axis="x", alpha=0.3)
    else:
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


#: the record columns in which what was left undone counts at the horizon, and how the title says so
AT_THE_HORIZON = {"makespan_s": " (failed at the horizon)",
                  "completion_mean_s": " (undone tasks at the horizon)"}


def episode_boxes(
    episodes: pd.DataFrame,
    metrics: Sequence[str] = ("makespan_s", "distance_m", "conflicts"),
) -> Figure:
    """SUMO episodes: one panel per metric, one row of boxes per strategy, named as the tables name
    them; crashed episodes excluded (their number is given in the title), failed ones at the horizon."""
    n_failed = int(is_failed(episodes).sum())
    n_names = episodes.loc[~is_failed(episodes), "strategy"].nunique()
    fig = Figure(figsize=(4.0 * len(metrics) + 1.6, 0.45 * n_names + 1.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.06)  # room between panels for their end tick labels
    axes = fig.subplots(1, len(metrics), squeeze=False, sharey=True)[0]
    for ax, metric in zip(axes, metrics, strict=True):
        _strategy_boxes(ax, episodes, metric, label=str, horizontal=True)
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.set_title(metric_label(metric) + AT_THE_HORIZON.get(metric, ""),
                     fontsize="medium")
        ax.set_xlabel("")
    suffix = f" ({n_failed} crashed episode(s) excluded)" if n_failed else ""
    fig.suptitle("SUMO episodes per strategy (box: quartiles, line: median, diamond: mean)" + suffix,
                 fontsize="medium")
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
                ax.bar_label(bar, labels=[f"{duration(seconds / decisions)}\nper decision"],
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
                             label="training")], loc="best")
    ax.grid(axis="y", alpha=0.3)
    return fig


CLOSURE_COLUMNS = ["target", "begin_s", "end_s", "source", "permanent"]


def closure_frame(closed: Iterable[str] | pd.DataFrame) -> pd.DataFrame:
    """Closures as a DataFrame (target, begin_s, end_s, source, permanent); bare ids are closed for
    the whole run. ``permanent`` — the network's own closure for the whole simulated time, drawn apart
    from the closures of the run — defaults to closed from 0 s to ∞."""
    if isinstance(closed, pd.DataFrame):
        out = closed.copy()
    else:
        out = pd.DataFrame({"target": list(closed)})
    defaults = {"begin_s": 0.0, "end_s": np.inf, "source": ""}
    for col, value in defaults.items():
        out[col] = out[col].fillna(value) if col in out.columns else value
    out["target"] = out["target"].astype(str)
    out["begin_s"] = out["begin_s"].astype(float)
    out["end_s"] = out["end_s"].astype(float)
    if "permanent" not in out.columns:
        out["permanent"] = (out["begin_s"] <= 0) & ~np.isfinite(out["end_s"])
    out["permanent"] = out["permanent"].astype(bool)
    return out[CLOSURE_COLUMNS].reset_index(drop=True)


def closure_edges(closures: pd.DataFrame, edge_ids: Iterable[str]) -> pd.DataFrame:
    """The closures with the edge each concerns and whether it is a lane closure.

    A target naming an edge closes it; ``EDGE_i`` of a known edge closes lane i; other
    targets are dropped. Adds columns ``edge`` and ``lane`` (bool).
    """
    known = set(edge_ids)
    out = closure_frame(closures)
    parts = out["target"].str.rpartition("_").reindex(columns=[0, 2], fill_value="")
    head, tail = parts[0].astype(str), parts[2].astype(str)
    lane = ~out["target"].isin(known) & head.isin(known) & tail.str.isdigit()
    out["edge"] = np.where(lane, head, out["target"])
    out["lane"] = lane.to_numpy()
    return out[out["edge"].isin(known)].reset_index(drop=True)


# Closure styles (colour, line width): the network's own permanent closures dark and solid, the
# run's closures red (edges) or orange (lanes) and dashed.
PERMANENT = ("0.2", 3.0)
EDGE_CLOSED = ("red", 3.5)
LANE_CLOSED = ("darkorange", 2.5)


def closure_style(lane: bool, permanent: bool) -> tuple[str, float, str]:
    """(colour, width, line style) of a closed edge or lane on a map."""
    if permanent:
        return PERMANENT[0], PERMANENT[1] * (0.6 if lane else 1.0), "-"
    return (*(LANE_CLOSED if lane else EDGE_CLOSED), "--")


def _draw_network(ax: Axes, edges: pd.DataFrame, closures: pd.DataFrame) -> list[Line2D]:
    """Grey roads with closures on top; returns the legend handles of what was drawn."""
    segments = edges[["x0", "y0", "x1", "y1"]].to_numpy(dtype=float).reshape(-1, 2, 2)
    ax.add_collection(LineCollection(segments, colors="0.6", linewidths=1.0, zorder=1))
    found = closure_edges(closures, edges["edge"])
    handles = [Line2D([], [], color="0.6", lw=1.0, label="road")]
    for (permanent, lane), group in found.groupby(["permanent", "lane"], sort=True):
        color, width, style = closure_style(lane, permanent)
        mask = edges["edge"].isin(set(group["edge"])).to_numpy()
        ax.add_collection(LineCollection(segments[mask], colors=color, linewidths=width,
                                         linestyles=style, zorder=3 if permanent else 3.5))
        what = "lane" if lane else "edge"
        when = ("by the network, the whole run" if permanent
                else "during the run (see the closure timeline)")
        handles.append(Line2D([], [], color=color, lw=width, ls=style,
                              label=f"{what} closed {when} ({len(group)})"))
    return handles


def _place_labels(ax: Axes, points: pd.DataFrame, fontsize: float = 7.0) -> None:
    """Write each point's ``label`` beside it, at the first of eight offsets whose box
    overlaps no label already placed (the least-overlapping one otherwise)."""
    if "label" not in points.columns:
        return
    points = points[points["label"].notna()]
    if points.empty:
        return
    fig = ax.figure
    ax.autoscale_view()
    ax.apply_aspect()
    px = fontsize * fig.dpi / 72
    offsets = [(4, 4), (4, -4), (-4, 4), (-4, -4), (0, 9), (0, -9), (9, 0), (-9, 0)]
    placed: list[tuple[float, float, float, float]] = []

    def overlap(box: tuple[float, float, float, float]) -> float:
        x0, y0, x1, y1 = box
        return sum(max(0.0, min(x1, b[2]) - max(x0, b[0])) * max(0.0, min(y1, b[3]) - max(y0, b[1]))
                   for b in placed)

    for x, y, text in points[["x", "y", "label"]].itertuples(index=False):
        text = str(text)
        dx, dy = ax.transData.transform((x, y))
        w, h = 0.6 * px * len(text), px
        best = None
        for ox, oy in offsets:
            sx, sy = ox * fig.dpi / 72, oy * fig.dpi / 72
            x0 = dx + sx if ox >= 0 else dx + sx - w
            y0 = dy + sy if oy >= 0 else dy + sy - h
            box = (x0, y0, x0 + w, y0 + h)
            score = overlap(box)
            if best is None or score < best[0]:
                best = (score, (ox, oy), box)
            if score == 0:
                break
        _, (ox, oy), box = best
        placed.append(box)
        ax.annotate(text, (x, y), xytext=(ox, oy), textcoords="offset points", fontsize=fontsize,
                    ha="left" if ox >= 0 else "right", va="bottom" if oy >= 0 else "top",
                    zorder=6, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                                    "alpha": 0.7})


def _finish_map(ax: Axes, title: str) -> None:
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)


def _draw_points(ax: Axes, depots: pd.DataFrame, tasks: pd.DataFrame) -> list[Line2D]:
    markers = ((depots, "s", "tab:blue", 70, "depot"), (tasks, "*", "tab:orange", 160,
                                                          "inspection task"))
    handles = []
    for points, marker, color, size, name in markers:
        if points is None or points.empty:
            continue
        ax.scatter(points["x"], points["y"], marker=marker, s=size, c=color, edgecolors="black",
                   zorder=4)
        handles.append(Line2D([], [], ls="", marker=marker, ms=8 if marker == "s" else 12,
                              mfc=color, mec="black", label=f"{name} ({len(points)})"))
    return handles


def network_map(
    edges: pd.DataFrame,
    closed: Iterable[str] | pd.DataFrame,
    depots: pd.DataFrame,
    tasks: pd.DataFrame,
    title: str = "Road network",
) -> Figure:
    """Road network with closures, depots as squares and tasks as stars.

    ``edges`` has one row per straight segment (edge, x0, y0, x1, y1; several
    rows per edge allowed). ``closed`` is either edge/lane ids closed for the
    whole run or a closures DataFrame (target, begin_s, end_s, source and
    optionally permanent, see :func:`closure_frame`): the network's permanent
    closures are drawn dark and solid, the run's closures dashed, edges red and
    lanes (``EDGE_i``) orange. ``depots`` and ``tasks`` have x, y and optionally a ``label``,
    written next to each marker where it overlaps no other label. Axes keep
    equal aspect.
    """
    fig = Figure(figsize=(7, 8), layout="constrained")
    ax = fig.add_subplot()
    handles = _draw_network(ax, edges, closure_frame(closed))
    handles += _draw_points(ax, depots, tasks)
    _place_labels(ax, pd.concat([depots, tasks], ignore_index=True))
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize="small")
    _finish_map(ax, title)
    return fig


def fleet_frame(
    edges: pd.DataFrame,
    closed: Iterable[str],
    vehicles: pd.DataFrame,
    tasks: pd.DataFrame,
    title: str = "",
    size_px: int = 640,
) -> Figure:
    """One moment of an episode: the network with the edges ``closed`` now in red, the open
    ``tasks`` as stars and the fleet ``vehicles`` as circles, one colour each, labelled
    (``vehicles``: x, y, label; ``tasks``: x, y). A square of ``size_px`` pixels, no legend, for
    an environment's ``rgb_array`` frames."""
    fig = Figure(figsize=(size_px / 100, size_px / 100), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    _draw_network(ax, edges, closure_frame(closed))
    if not tasks.empty:
        ax.scatter(tasks["x"], tasks["y"], marker="*", s=160, c="tab:orange", edgecolors="black", zorder=4)
    colors = [f"C{(0, 2, 3, 4, 5, 6, 7, 8, 9)[i % 9]}" for i in range(len(vehicles))]  # orange is for tasks
    if not vehicles.empty:
        ax.scatter(vehicles["x"], vehicles["y"], marker="o", s=60, c=colors, edgecolors="black", zorder=5)
    _place_labels(ax, vehicles)
    _finish_map(ax, title)
    ax.set_xlabel("")
    ax.set_ylabel("")
    return fig


def routes_map(
    edges: pd.DataFrame,
    trajectories: pd.DataFrame,
    closed: Iterable[str] | pd.DataFrame = (),
    depots: pd.DataFrame | None = None,
    tasks: pd.DataFrame | None = None,
    title: str = "Routes",
) -> Figure:
    """The path each fleet vehicle drove (``trajectories``: time_s, vehicle, x, y of one
    strategy and episode) over the network, one colour per vehicle, start as a
    circle and end as a cross; closures, depots and tasks as in :func:`network_map`."""
    fig = Figure(figsize=(7, 8), layout="constrained")
    ax = fig.add_subplot()
    handles = _draw_network(ax, edges, closure_frame(closed))
    for i, (vehicle, path) in enumerate(trajectories.sort_values("time_s").groupby(
            "vehicle", sort=True)):
        color = f"C{i % 10}"
        ax.plot(path["x"], path["y"], color=color, lw=2.0, alpha=0.85, zorder=2)
        ax.plot(path["x"].iloc[0], path["y"].iloc[0], "o", color=color, mec="black", zorder=5)
        ax.plot(path["x"].iloc[-1], path["y"].iloc[-1], "X", color=color, mec="black", ms=8,
                zorder=5)
        handles.append(Line2D([], [], color=color, lw=2.0,
                              label=f"{vehicle} ({path['time_s'].iloc[-1]:.0f} s)"))
    handles += _draw_points(ax, depots, tasks)
    if tasks is not None:
        _place_labels(ax, tasks)
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize="small")
    _finish_map(ax, title)
    return fig


#: Rows of a closure timeline that get a tick label each; a longer one is drawn unlabelled.
MAX_LABELLED_ROWS = 60


def closure_timeline(
    closures: pd.DataFrame, horizon_s: float | None = None, title: str = "Closures over time", *,
    begin_s: float = 0.0,
) -> Figure:
    """One row per closed target of the run, a bar per closure from begin_s to end_s (open-ended ones
    to the end, marked ▶), coloured by ``source``, over the simulated time ``begin_s`` to
    ``begin_s + horizon_s`` (a dotted line marks its end). ``permanent`` closures and those outside the
    simulated time are counted in the title, not drawn. The bars are one collection and the figure's
    height stops growing past :data:`MAX_LABELLED_ROWS` rows, so 100,000 closures draw in seconds."""
    frame = closure_frame(closures)
    right = begin_s + horizon_s if horizon_s else None
    shown = frame[~frame["permanent"]]
    begin, end = shown["begin_s"].to_numpy(float), shown["end_s"].to_numpy(float)
    outside = (begin >= right) | (end <= begin_s) if right is not None else np.zeros(len(shown), dtype=bool)
    found = shown[~outside].reset_index(drop=True)
    begin, end = begin[~outside], end[~outside]
    if right is None:
        finite = end[np.isfinite(end)]
        right = float(max(finite.max() if len(finite) else 0.0, begin.max() if len(begin) else 0.0,
                          begin_s + 1.0))
    targets = list(found["target"].drop_duplicates())
    labelled = len(targets) <= MAX_LABELLED_ROWS
    fig = Figure(figsize=(8, max(2.2, 0.4 * min(len(targets), MAX_LABELLED_ROWS) + 1.6)),
                 layout="constrained")
    ax = fig.add_subplot()
    sources = list(found["source"].drop_duplicates())
    colors = {src: f"C{i % 10}" for i, src in enumerate(sources)}
    start = np.maximum(begin, begin_s)
    stop = np.maximum(np.minimum(end, right), start)
    rows = found["target"].map({t: i for i, t in enumerate(targets)}).to_numpy(float)
    corners = np.stack([np.stack([start, rows - 0.3], -1), np.stack([start, rows + 0.3], -1),
                        np.stack([stop, rows + 0.3], -1), np.stack([stop, rows - 0.3], -1)], axis=1)
    rgba = np.array([to_rgba(colors[src]) for src in sources]).reshape(-1, 4)
    source = found["source"].map(sources.index).to_numpy(int)
    ax.add_collection(PolyCollection(corners, facecolors=rgba[source], linewidths=0.8,
                                     edgecolors="black" if labelled else "none"))
    beyond = ~np.isfinite(end) | (end > right)
    if beyond.any():
        ax.plot(np.full(int(beyond.sum()), right), rows[beyond], ">", color="black", ms=6, ls="")
    if horizon_s:
        ax.axvline(right, color="black", ls=":", lw=1)
    ax.set_yticks(range(len(targets)) if labelled else [], targets if labelled else [])
    ax.set_ylim(max(len(targets), 1) - 0.5, -0.5)
    ax.set_xlim(begin_s, begin_s + (right - begin_s) * 1.03)
    ax.set_xlabel("Simulated time (s)")
    ax.set_ylabel("Closed edge or lane" if labelled else f"{len(targets)} closed edges or lanes")
    notes = []
    if frame["permanent"].any():
        notes.append(f"{int(frame['permanent'].sum())} permanent closure(s) of the network not shown")
    if outside.any():
        notes.append(f"{int(outside.sum())} outside the simulated time, never applied")
    ax.set_title((title if len(found) else f"{title}: none during the run")
                 + (f"\n({'; '.join(notes)})" if notes else ""), fontsize="medium")
    if sources:
        ax.legend(handles=[Patch(facecolor=colors[s], edgecolor="black",
                                 label=Path(s).name or "unnamed") for s in sources],
                  loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", title="source")
    ax.grid(axis="x", alpha=0.3)
    return fig


def ablation_bars(
    table: pd.DataFrame,
    metric: str,
    variant_col: str = "variant",
    title: str | None = None,
    stat: str = "mean",
) -> Figure:
    """``stat`` ("mean", or "iqm" for a :func:`~pgmarl_sumo.analysis.stats.seed_level` table) of
    ``metric`` per variant with its confidence interval as error bars.

    ``table`` is a :func:`~pgmarl_sumo.analysis.stats.describe` or
    :func:`~pgmarl_sumo.analysis.stats.seed_level` result grouped by ``variant_col``; rows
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
