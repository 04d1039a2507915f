"""The value weight of a finished tuning sweep (``examples/tune-value-weight.toml``): per weight and
district, the primary paired ratio of mean completion time against weight 0 (failures at the horizon),
and the weight whose geometric mean of the two is least: the default of ``--value-weight``.

    python examples/tune_value_weight.py runs/tune-value-weight/report
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.analysis.paired import paired_comparison

METRIC = "completion_mean_s"
REFERENCE = "weight 0"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("report", type=Path)
    args = p.parse_args()
    episodes = pd.read_csv(args.report / "episodes.csv")
    ratios = {}
    print(f"| weight | scenario | mean completion (s) | success | ÷ {REFERENCE} [95% CI] "
          "| win / tie / loss |")
    print("| --- | --- | --- | --- | --- | --- |")
    for scenario, part in episodes.groupby(episodes.scenario.map(lambda s: Path(s).stem)):
        t = paired_comparison(part, METRIC, REFERENCE)
        for label, r in t.iterrows():
            ratios.setdefault(label, []).append(r.ratio_gmean)
            mean = part.loc[part.strategy == label, METRIC].mean()
            print(f"| {label} | {scenario} | {mean:.1f} | {r.success:.0%} | {r.ratio_gmean:.3f} "
                  f"[{r.ratio_low:.3f}, {r.ratio_high:.3f}] | {r.wins:.0f} / {r.ties:.0f} / {r.losses:.0f} |")
    pooled = {label: float(np.exp(np.mean(np.log(r)))) for label, r in ratios.items()}
    best = min(pooled, key=pooled.__getitem__)
    print("\n" + ", ".join(f"{label}: {g:.3f}" for label, g in pooled.items()))
    print(f"least geometric mean over the districts: {best} ({pooled[best]:.3f})")


if __name__ == "__main__":
    main()
