"""The tables of ``docs/results/ppo.md``: PPO beside the other strategies over several training seeds.

Each folder is one seed's output of ``examples/ppo_grid.py`` (its ``eval.csv``) or of
``examples/ppo_sumo.py`` (its ``episodes.csv``): every strategy on the same episodes.
Per strategy, pooled over the folders: the success rate with its Wilson 95% interval;
per metric the mean over all episodes (a failed episode counts at the step cap or the
horizon, as the records hold it) with a 95% percentile bootstrap interval over episodes,
and each seed's own mean, since episodes of one trained policy are not independent; and
the paired ratio of the makespan to the reference strategy's on the same episode
(geometric mean, bootstrap 95% interval). ``--curve``: the learning curves instead, each
seed's ``learning_curve.csv`` averaged over fifths of its training.

    python examples/ppo_table.py runs/ppo-grid-0 runs/ppo-grid-1 runs/ppo-grid-2
    python examples/ppo_table.py --curve runs/ppo-grid-0 runs/ppo-grid-1 runs/ppo-grid-2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.analysis.paired import geometric_mean_ci
from pgmarl_sumo.analysis.stats import bootstrap_ci, wilson

#: per world: records file, episode column, metrics, makespan column, reference strategy
WORLDS = {
    "eval.csv": ("iteration", ("total_steps", "collisions", "makespan"), "makespan", "hungarian-bfs"),
    "episodes.csv": ("episode", ("tasks_done", "makespan_s", "distance_m", "conflicts"), "makespan_s",
                     "nexthop"),
}


def load(folders: list[Path]) -> tuple[pd.DataFrame, tuple]:
    name = "eval.csv" if (folders[0] / "eval.csv").is_file() else "episodes.csv"
    frames = [pd.read_csv(f / name).assign(seed_folder=i) for i, f in enumerate(folders)]
    return pd.concat(frames, ignore_index=True), WORLDS[name]


def table(df: pd.DataFrame, world: tuple) -> str:
    episode, metrics, makespan, reference = world
    ref = df[df.strategy == reference].set_index(["seed_folder", episode])[makespan]
    head = ["strategy", "n", "success [95% CI]", *[f"{m} mean [95% CI] (per seed)" for m in metrics],
            f"{makespan} ÷ {reference} [95% CI]"]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(["---"] + ["---:"] * (len(head) - 1)) + " |"]
    for name, g in df.groupby("strategy", sort=False):
        ok = g.success.astype(bool)
        low, high = wilson(int(ok.sum()), len(g))
        seeds = g.seed_folder.nunique()
        cells = [name, f"{len(g)} ({seeds} seed{'s' if seeds > 1 else ''})",
                 f"{ok.mean():.0%} [{low:.0%}, {high:.0%}]"]
        for m in metrics:
            x = g[m].to_numpy(dtype=float)
            lo, hi = bootstrap_ci([x], np.mean, (0.0, np.inf))
            seeds = " / ".join(f"{v:.1f}" for v in g.groupby("seed_folder")[m].mean())
            cells.append(f"{x.mean():.1f} [{lo:.1f}, {hi:.1f}] ({seeds})")
        mine = g.set_index(["seed_folder", episode])[makespan]
        both = mine.index.intersection(ref.index)
        ratio = (mine[both] / ref[both]).to_numpy(dtype=float)
        gm, lo, hi = geometric_mean_ci(ratio[np.isfinite(ratio) & (ratio > 0)])
        cells.append(f"{gm:.2f} [{lo:.2f}, {hi:.2f}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def curves(folders: list[Path]) -> str:
    """Per seed and fifth of training: its share of the budget and the curve's columns, averaged."""
    lines = []
    for i, folder in enumerate(folders):
        curve = pd.read_csv(folder / "learning_curve.csv")
        clock = "agent_steps" if "agent_steps" in curve else "decisions"
        cols = [c for c in ("return", "success", "tasks_done", "makespan_s") if c in curve]
        if not lines:
            lines = ["| seed folder | fifth | " + clock + " up to | " + " | ".join(cols) + " |",
                     "| --- | ---: | ---: | " + " | ".join(["---:"] * len(cols)) + " |"]
        fifth = np.minimum(np.arange(len(curve)) * 5 // len(curve), 4)
        for k, g in curve.groupby(fifth):
            means = " | ".join(f"{g[c].astype(float).mean():.2f}" for c in cols)
            lines.append(f"| {folders[i].name} | {k + 1} | {int(g[clock].iloc[-1])} | {means} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="one output folder per training seed")
    ap.add_argument("--curve", action="store_true", help="the learning curves instead of the results")
    args = ap.parse_args()
    if args.curve:
        print(curves(args.folders))
        return
    df, world = load(args.folders)
    print(table(df, world))


if __name__ == "__main__":
    main()
