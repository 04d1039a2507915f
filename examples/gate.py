"""The headroom gate of finished runs: the oracle row's paired ratio against the toughest fair row.

Reads the ``episodes.csv`` of each folder (a ``run`` output or a sweep's ``report/``), keeps one
``--scenario``, and names every row ``strategy@VALUE`` by the ``--tag`` column (e.g. ``closure_info``:
a sweep's ``global`` and ``local`` cells share their episodes), or ``strategy@folder`` when more than
one folder is given. Prints the gate as a markdown table row
(:func:`pgmarl_sumo.analysis.gates.headroom_gate`).

    python examples/gate.py runs/e1-district10 --metric completion_mean_s --oracle vrp-oracle \\
        --fair hungarian-bfs-replan,vrp,vrp-centroids
    python examples/gate.py runs/exp-worksites/report --scenario irregular --tag closure_info \\
        --metric makespan_s --oracle hungarian-bfs-replan@global --fair hungarian-bfs-replan@local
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
    p.add_argument("--scenario", help="keep this scenario's episodes only")
    p.add_argument("--tag", help="a column whose value names each row's setting")
    args = p.parse_args()
    frames = []
    for run in args.runs:
        df = pd.read_csv(run / "episodes.csv")
        if args.scenario:
            df = df[df["scenario"].map(lambda s: Path(s).stem) == args.scenario]
        if args.tag:
            df["strategy"] = df["strategy"] + "@" + df[args.tag].astype(str)
        elif len(args.runs) > 1:
            df["strategy"] = df["strategy"] + "@" + run.name
        frames.append(df)
    fair = args.fair.split(",")
    g = headroom_gate(pd.concat(frames), args.metric, args.oracle, fair, args.reference or fair[0])
    print("| scenario | oracle | toughest fair row | oracle ÷ toughest [95% CI] (n) | gap | censored | "
          "success oracle / toughest | only oracle / only toughest failed | gate |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    where = args.scenario or ", ".join(Path(s).stem for s in pd.concat(frames).scenario.unique())
    print(f"| {where} | {args.oracle} | {g.toughest} | {g.ratio:.3f} [{g.low:.3f}, {g.high:.3f}] ({g.n}) | "
          f"{g.gap:.1%} | {g.censored:.3f} | {g.oracle_success:.0%} / {g.toughest_success:.0%} | "
          f"{g.oracle_failed} / {g.toughest_failed} | "
          f"{'passes' if g.passes else 'fails'} |")


if __name__ == "__main__":
    main()
