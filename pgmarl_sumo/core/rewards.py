"""PG-MARL reward weights and the shaping form: one config for both worlds.

Defaults are the paper's (Section 3.1): task +200, collision −15, step −0.5,
shaping weight η = 1.5 with Φ the BFS distance to the agent's target. Shaping forms:
``paper`` pays ``η·(d(s) − d(s′))`` (Equation 3; drops γ), ``ng`` ``η·(d(s) − γ·d(s′))``
(the Ng–Harada–Russell form, which leaves optimal policies unchanged), ``none``
nothing. The terminal potential is 0, and a step whose target changed because a task
was completed is shaped with the old target, so the jump is never charged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pgmarl_sumo.core.validation import UNIT, check_fields

Shaping = Literal["paper", "ng", "none"]
SHAPINGS: tuple[str, ...] = ("paper", "ng", "none")


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights; defaults are the paper's values."""

    task: float = 200.0
    """Reward for completing a task (any task the agent steps onto)."""
    collision: float = -15.0
    """Penalty per blocked move (static or agent collision)."""
    step: float = -0.5
    """Cost per time step while the agent has a target."""
    eta: float = 1.5
    """Shaping weight η."""
    shaping: Shaping = "paper"
    """Shaping form: paper, ng or none."""
    gamma: float = 0.95
    """Discount used by the ng form (the Q-learning γ)."""

    def __post_init__(self) -> None:
        check_fields(self, gamma=UNIT)
