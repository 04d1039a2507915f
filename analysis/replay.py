"""Animated replay of one SUMO episode: the network, the run's closures opening and closing, the
fleet heading for its tasks, and tasks turning done, with a clock.

:func:`write_replay` takes the DataFrames of a ``run`` output folder (edge
segments of the net, the closures with their ``permanent`` flag, ``trajectories.parquet``,
``tasks.csv``) and writes a GIF through matplotlib's Pillow writer, or an MP4
when ffmpeg is installed. The network's permanent closures are drawn once; a
strip under the map shows the run's closures over the simulated time and where
the clock stands. A vehicle's target is drawn as a dotted line to the next task
it completes (the records keep who did each task, not every reassignment).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.animation import FFMpegWriter, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .figures import _finish_map, closure_edges, closure_style

__all__ = ["point_on_edges", "replay_figure", "write_replay"]

DONE, PENDING = "tab:green", "tab:orange"


def point_on_edges(edges: pd.DataFrame, points: pd.DataFrame) -> np.ndarray:
    """x, y of each (edge, pos) row of ``points``: ``pos`` metres along the edge's
    segments (clipped to its length); NaN for an edge not in ``edges``."""
    out = np.full((len(points), 2), np.nan)
    shapes = {e: g[["x0", "y0", "x1", "y1"]].to_numpy(float) for e, g in edges.groupby("edge")}
    for i, (edge, pos) in enumerate(points[["edge", "pos"]].itertuples(index=False)):
        seg = shapes.get(str(edge))
        if seg is None:
            continue
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        ends = np.cumsum(length)
        at = float(np.clip(pos, 0.0, ends[-1]))
        k = min(int(np.searchsorted(ends, at)), len(seg) - 1)
        frac = (at - (ends[k] - length[k])) / length[k] if length[k] > 0 else 0.0
        out[i] = seg[k, :2] + frac * (seg[k, 2:] - seg[k, :2])
    return out


def _frame_times(times: np.ndarray, max_frames: int) -> np.ndarray:
    unique = np.unique(times)
    if unique.size <= max_frames:
        return unique
    return unique[np.unique(np.linspace(0, unique.size - 1, max_frames).round().astype(int))]


def _writer(path: Path, fps: int):
    if path.suffix.lower() == ".gif":
        return PillowWriter(fps=fps)
    if path.suffix.lower() == ".mp4":
        if not FFMpegWriter.isAvailable():
            raise ValueError(f"{path}: writing MP4 needs ffmpeg, which is not installed; use .gif")
        return FFMpegWriter(fps=fps)
    raise ValueError(f"{path}: the replay is written as .gif (or .mp4 with ffmpeg)")


def _clock(seconds: float) -> str:
    """``h:mm:ss`` of a time in seconds."""
    whole = int(round(seconds))
    return f"{whole // 3600}:{whole // 60 % 60:02d}:{whole % 60:02d}"


def write_replay(
    edges: pd.DataFrame,
    closures: pd.DataFrame,
    trajectories: pd.DataFrame,
    tasks: pd.DataFrame,
    path: str | Path,
    *,
    strategy: str,
    episode: int,
    fps: int = 8,
    max_frames: int = 120,
    dpi: int = 80,
    simulated_s: tuple[float, float] | None = None,
) -> Path:
    """Write the replay of ``strategy``'s ``episode`` to ``path`` (.gif, or .mp4 with ffmpeg).

    ``trajectories`` and ``tasks`` are a run's whole records (rows of other
    strategies and episodes are ignored); at most ``max_frames`` evenly spaced
    simulation times are drawn. ``simulated_s`` (begin, end) spans the clock's
    strip (default: the episode's first and last recorded times). Raises
    ``ValueError`` when the episode has no trajectory rows or the file type
    cannot be written.
    """
    path = Path(path)
    writer = _writer(path, fps)
    fig, draw, times = replay_figure(edges, closures, trajectories, tasks, strategy=strategy,
                                     episode=episode, max_frames=max_frames, dpi=dpi,
                                     simulated_s=simulated_s)
    draw(float(times[0]))
    fig.draw_without_rendering()
    fig.set_layout_engine("none")  # the layout of the first frame holds for all
    path.parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(fig, str(path), dpi):
        for t in times:
            draw(float(t))
            writer.grab_frame()
    return path


def replay_figure(
    edges: pd.DataFrame,
    closures: pd.DataFrame,
    trajectories: pd.DataFrame,
    tasks: pd.DataFrame,
    *,
    strategy: str,
    episode: int,
    max_frames: int = 120,
    dpi: int = 80,
    simulated_s: tuple[float, float] | None = None,
) -> tuple[Figure, Callable[[float], None], np.ndarray]:
    """The replay's figure, the function drawing it at a simulated time, and the frames' times (see
    :func:`write_replay`)."""
    traj = trajectories[(trajectories["strategy"] == strategy)
                        & (trajectories["episode"] == episode)]
    if traj.empty:
        raise ValueError(f"no trajectory rows for strategy {strategy!r}, episode {episode}")
    mine = tasks[(tasks["strategy"] == strategy) & (tasks["episode"] == episode)].reset_index(
        drop=True)
    task_xy = point_on_edges(edges, mine)
    done_at = pd.to_numeric(mine.get("done_at_s", pd.Series(np.nan, index=mine.index)),
                            errors="coerce").to_numpy(float)
    vehicles = sorted(traj["vehicle"].unique())
    by_time = {t: g.set_index("vehicle") for t, g in traj.groupby("time_s", sort=True)}
    times = _frame_times(traj["time_s"].to_numpy(float), max_frames)
    begin, end = simulated_s or (float(times[0]), float(times[-1]))

    segments = edges[["x0", "y0", "x1", "y1"]].to_numpy(float).reshape(-1, 2, 2)
    found = closure_edges(closures, edges["edge"])
    permanent, runtime = found[found["permanent"]], found[~found["permanent"]].reset_index(drop=True)
    edge_of_segment = edges["edge"].to_numpy()

    fig = Figure(figsize=(7, 8.4), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax, strip = fig.subplots(2, 1, height_ratios=[1, 0.14])
    ax.add_collection(LineCollection(segments, colors="0.65", linewidths=0.9, zorder=1))
    legend = []
    for lane, group in permanent.groupby("lane"):
        color, width, style = closure_style(lane, True)
        ax.add_collection(LineCollection(segments[np.isin(edge_of_segment, group["edge"])], colors=color,
                                         linewidths=width, linestyles=style, zorder=2))
        legend.append(Line2D([], [], color=color, lw=width, label=f"{'lane' if lane else 'edge'} closed by "
                             f"the network ({len(group)})"))
    closed = {}
    for lane in (False, True):
        color, width, style = closure_style(lane, False)
        closed[lane] = ax.add_collection(LineCollection([], colors=color, linewidths=width, linestyles=style,
                                                        zorder=3))
        if (runtime["lane"] == lane).any():
            legend.append(Line2D([], [], color=color, lw=width, ls=style,
                                 label=f"{'lane' if lane else 'edge'} closed during the run"))
    task_dots = ax.scatter(task_xy[:, 0], task_xy[:, 1], marker="*", s=170, c=PENDING,
                           edgecolors="black", zorder=4)
    for (x, y), name in zip(task_xy, mine["task_id"], strict=True):
        ax.annotate(str(name), (x, y), xytext=(5, 5), textcoords="offset points", fontsize=7,
                    zorder=6)
    colors = {v: f"C{i % 10}" for i, v in enumerate(vehicles)}
    cars = ax.scatter(np.zeros(len(vehicles)), np.zeros(len(vehicles)), s=60, marker="o",
                      c=[colors[v] for v in vehicles], edgecolors="black", zorder=5)
    aims = LineCollection([], colors=[colors[v] for v in vehicles], linewidths=1.2,
                          linestyles=":", zorder=4)
    ax.add_collection(aims)
    legend += [
        Line2D([], [], ls="", marker="*", ms=11, mfc=PENDING, mec="black", label="task pending"),
        Line2D([], [], ls="", marker="*", ms=11, mfc=DONE, mec="black", label="task done"),
        Line2D([], [], ls=":", color="black", label="vehicle → its next task"),
        *(Line2D([], [], ls="", marker="o", ms=8, mfc=colors[v], mec="black", label=str(v))
          for v in vehicles),
    ]
    fig.legend(handles=legend, loc="outside lower center", ncols=3, fontsize="small")
    _finish_map(ax, f"{strategy}, episode {episode}")
    ax.set_xticks([])  # tick labels would be laid out again in every frame
    ax.set_yticks([])
    ax.set_xlabel("")
    ax.set_ylabel("")

    rows = list(runtime["target"].drop_duplicates())
    for r in runtime.itertuples(index=False):
        color, width, _ = closure_style(r.lane, False)
        stop = min(r.end_s, end) if np.isfinite(r.end_s) else end
        strip.plot([max(r.begin_s, begin), stop], [rows.index(r.target)] * 2, color=color, lw=4,
                   solid_capstyle="butt")
    strip.set_xlim(begin, end)
    strip.set_ylim(len(rows) - 0.5 if rows else 0.5, -0.5)
    strip.set_yticks(range(len(rows)), rows, fontsize=6)
    strip.tick_params(axis="x", labelsize=7)
    strip.set_xlabel("simulated time (s): the run's closures and the clock", fontsize=7)
    cursor = strip.axvline(begin, color="black", lw=1.5)
    vehicle_task = mine.get("vehicle", pd.Series("", index=mine.index)).astype(str).to_numpy()

    def draw(t: float) -> None:
        active = runtime[(runtime["begin_s"] <= t) & (t < runtime["end_s"])]
        for lane, coll in closed.items():
            edges_now = set(active.loc[active["lane"] == lane, "edge"])
            coll.set_segments(segments[np.isin(edge_of_segment, list(edges_now))])
        is_done = done_at <= t
        task_dots.set_facecolor([DONE if d else PENDING for d in is_done])
        now = by_time.get(t)
        xy = np.full((len(vehicles), 2), np.nan)
        lines = []
        for i, v in enumerate(vehicles):
            if now is not None and v in now.index:
                xy[i] = now.loc[v, ["x", "y"]].to_numpy(float)
            ahead = np.flatnonzero((vehicle_task == v) & ~is_done & np.isfinite(done_at))
            if ahead.size and np.isfinite(xy[i]).all():
                nxt = ahead[np.argmin(done_at[ahead])]
                lines.append([xy[i], task_xy[nxt]])
            else:
                lines.append([[np.nan, np.nan], [np.nan, np.nan]])
        cars.set_offsets(xy)
        aims.set_segments(lines)
        cursor.set_xdata([t, t])
        ax.set_title(f"{strategy}, episode {episode} — {_clock(t - begin)} ({t:.0f} s)\n"
                     f"{int(is_done.sum())}/{len(mine)} tasks done, {len(active)} of the run's "
                     f"{len(runtime)} closure(s) in force", fontsize="medium")

    return fig, draw, times
