"""E1's results of a finished sweep: every row against the toughest fair row, and against the oracle.

Reads ``episodes.csv`` of a sweep's ``report/`` (``examples/exp-arrivals.toml``) and prints, per
scenario, a markdown table (:func:`pgmarl_sumo.analysis.gates.against_toughest`): the toughest fair
row, then per row its mean completion time, success, the primary paired ratio against the toughest
row with its 95% interval, win / tie / loss, the failures only it / only the toughest row had, the
pre-registered verdict (*beats* only when the whole interval lies below 0.95 and it failed no more
paired episodes) and its ratio against the oracle; last, per learned row, whether it beats with every
training seed (the pre-registered rule for a learned row).

    python examples/e1_results.py runs/exp-arrivals/report
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from pgmarl_sumo.analysis.gates import against_toughest

METRIC = "completion_mean_s"


def interval(ratio: float, low: float, high: float) -> str:
    return f"{ratio:.3f} [{low:.3f}, {high:.3f}]"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("report", type=Path)
    p.add_argument("--fair", default="hungarian-bfs-replan,vrp,vrp-centroids,vrp-sampled",
                   help="the non-learned, non-oracle rows; the first is the one they are ranked against")
    p.add_argument("--oracle", default="vrp-oracle")
    p.add_argument("--learned", default="vrp-value,vrp-value-weighted,vrp-potential",
                   help="the learned rows, each run as <row>-s<seed> for every training seed")
    p.add_argument("--seeds", default="0,1,2", help="the training seeds")
    args = p.parse_args()
    episodes = pd.read_csv(args.report / "episodes.csv")
    fair, seeds = args.fair.split(","), args.seeds.split(",")
    learned = {row: [f"{row}-s{seed}" for seed in seeds] for row in args.learned.split(",")}
    for scenario, part in episodes.groupby(episodes.scenario.map(lambda s: Path(s).stem)):
        t = against_toughest(part, METRIC, fair, fair[0], args.oracle)
        print(f"\n{scenario}: toughest fair row `{t.attrs['toughest']}`\n")
        print("| row | mean completion (s) | success | ÷ toughest [95% CI] | win / tie / loss | "
              "only it / only toughest failed | verdict | ÷ oracle [95% CI] |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for name in part.strategy.unique():
            r = t.loc[name]
            print(f"| `{name}` | {r['mean']:.1f} | {r.success:.0%} | "
                  f"{interval(r.ratio_gmean, r.ratio_low, r.ratio_high)} | "
                  f"{r.wins} / {r.ties} / {r.losses} | "
                  f"{r.only_it_failed} / {r.only_reference_failed} | {r.verdict} | "
                  f"{interval(r.oracle_ratio, r.oracle_low, r.oracle_high)} |")
        for row, names in learned.items():
            present = [name for name in names if name in t.index]
            if present:
                print(f"\n`{row}` beats the toughest on {scenario}: "
                      f"{'yes' if len(present) == len(names) and t.loc[present, 'beats'].all() else 'no'}"
                      f" ({sum(t.loc[present, 'beats'])} of {len(names)} training seeds beat it)")


if __name__ == "__main__":
    main()
