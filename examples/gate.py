"""The headroom gate of finished runs: the oracle row's paired ratio against the toughest fair row.

Reads each run folder's ``episodes.csv``; with more than one folder every row is named
``strategy@folder`` (the runs must share their episodes: the same scenario, seed and settings, e.g.
``global`` and ``local`` closure information). Prints the gate as one markdown table row
(:func:`pgmarl_sumo.analysis.gates.headroom_gate`).

    python examples/gate.py runs/e1-district10 --metric completion_mean_s --oracle vrp-oracle \\
        --fair hungarian-bfs-replan,vrp,vrp-centroids
    python examples/gate.py runs/e2-global runs/e2-local --metric makespan_s \\
        --oracle hungarian-bfs-replan@e2-global --fair hungarian-bfs-replan@e2-local
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from pgmarl_sumo.analysis.gates import headroom_gate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--metric", required=True)
    p.add_argument("--oracle", required=True)
    p.add_argument("--fair", required=True, help="comma-separated rows")
    p.add_argument("--reference", help="the row the fair ones are ranked against (default: the first)")
    args = p.parse_args()
    frames = []
    for run in args.runs:
        df = pd.read_csv(run / "episodes.csv")
        if len(args.runs) > 1:
            df["strategy"] = df["strategy"] + "@" + run.name
        frames.append(df)
    fair = args.fair.split(",")
    g = headroom_gate(pd.concat(frames), args.metric, args.oracle, fair, args.reference or fair[0])
    print("| oracle | toughest fair row | oracle ÷ toughest [95% CI] (n) | gap | censored | "
          "only oracle / only toughest failed | gate |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print(f"| {args.oracle} | {g.toughest} | {g.ratio:.3f} [{g.low:.3f}, {g.high:.3f}] ({g.n}) | "
          f"{g.gap:.1%} | {g.censored:.3f} | {g.oracle_failed} / {g.toughest_failed} | "
          f"{'passes' if g.passes else 'fails'} |")


if __name__ == "__main__":
    main()
