"""PG-MARL reward terms of one grid step, returned by name so reports can split the return.

The weights and the shaping forms are :class:`~pgmarl_sumo.core.rewards.RewardConfig`'s.
"""

from __future__ import annotations

import numpy as np

from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.grid.fleet import StepOutcome


def reward_terms(cfg: RewardConfig, out: StepOutcome) -> dict[str, np.ndarray]:
    """Per-agent reward terms of one step: task, collision, step, shaping."""
    active = out.active
    finite = np.isfinite(out.dist_before) & np.isfinite(out.dist_after)
    before, after = np.where(finite, out.dist_before, 0.0), np.where(finite, out.dist_after, 0.0)
    if cfg.shaping == "paper":
        shaping = cfg.eta * (before - after)
    elif cfg.shaping == "ng":
        shaping = cfg.eta * (before - cfg.gamma * after)
    else:
        shaping = np.zeros(active.size)
    return {
        "task": np.where(active, cfg.task * out.completed, 0.0),
        "collision": np.where(active, cfg.collision * out.collided, 0.0),
        "step": np.where(active, cfg.step, 0.0),
        "shaping": np.where(active & finite, shaping, 0.0),
    }


def total_reward(terms: dict[str, np.ndarray]) -> np.ndarray:
    """Sum of the reward terms per agent."""
    return terms["task"] + terms["collision"] + terms["step"] + terms["shaping"]
