"""Reports, statistics and figures from pgmarl-sumo records (pandas DataFrames).

Pure functions: DataFrames in; DataFrames, markdown strings or matplotlib
Figures out. No I/O, and nothing imported from the simulator side.
"""

from .claims import check_claims, paper_claims
from .figures import (
    ablation_bars,
    closure_frame,
    closure_timeline,
    collisions_box,
    compute_time,
    episode_boxes,
    network_map,
    routes_map,
    steps_box,
    training_collisions,
    training_steps,
)
from .labels import metric_label, strategy_colors, strategy_label
from .markdown import interval, strategy_table, table
from .stats import (
    as_bool,
    bootstrap_ci,
    describe,
    iqm,
    is_failed,
    metric_domain,
    ratio_to,
    seed_level,
    success_rate,
    training_curve,
)

__all__ = [
    "ablation_bars",
    "as_bool",
    "bootstrap_ci",
    "check_claims",
    "closure_frame",
    "closure_timeline",
    "collisions_box",
    "compute_time",
    "describe",
    "episode_boxes",
    "interval",
    "iqm",
    "is_failed",
    "metric_domain",
    "metric_label",
    "network_map",
    "paper_claims",
    "ratio_to",
    "routes_map",
    "seed_level",
    "steps_box",
    "strategy_colors",
    "strategy_label",
    "strategy_table",
    "success_rate",
    "table",
    "training_collisions",
    "training_curve",
    "training_steps",
]
