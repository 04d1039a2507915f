"""Reader-facing names and colours for strategies and metrics."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["duration", "metric_label", "strategy_colors", "strategy_label"]

STRATEGY_LABELS = {
    "greedy": "Greedy",
    "hungarian-bfs": "Auction+BFS",
    "pgmarl": "PG-MARL",
}

# Fixed colours for the paper's strategies (PG-MARL green, as in its Figure 5).
_STRATEGY_COLORS = {"greedy": "C0", "hungarian-bfs": "C1", "pgmarl": "C2"}

METRIC_LABELS = {
    "total_steps": "Total steps (cell moves of the fleet)",
    "makespan": "Makespan (time steps)",
    "collisions": "Collisions per episode",
    "static_collisions": "Collisions with obstacles per episode",
    "agent_collisions": "Collisions between agents per episode",
    "return": "Episode return",
    "exec_s": "Execution time (s)",
    "makespan_s": "Makespan (s)",
    "completion_mean_s": "Mean completion time (s)",
    "distance_m": "Distance driven (m)",
    "conflicts": "Fleet conflicts per episode",
    "fleet_lost": "Fleet vehicles lost per episode",
    "background_time_loss_s": "Background traffic's time loss (s)",
    "teleports": "Teleports per episode",
    "emergency_stops": "Emergency stops per episode",
    "reroutes": "Reroutes per episode",
    "tasks_done": "Tasks done",
    "compute_s": "Decision time (s)",
}


def strategy_label(name: str) -> str:
    """The paper's name for a strategy id (``hungarian-bfs`` → ``Auction+BFS``)."""
    return STRATEGY_LABELS.get(name, name)


def metric_label(name: str) -> str:
    """A readable axis label for a record column."""
    return METRIC_LABELS.get(name, name.replace("_", " "))


def strategy_colors(names: Iterable[str]) -> dict[str, str]:
    """A colour per strategy: fixed ones for the paper's, the next free cycle colours after."""
    spare = (f"C{i}" for i in range(3, 100))
    return {name: _STRATEGY_COLORS.get(name) or next(spare) for name in names}


def duration(seconds: float) -> str:
    """A time in the unit that keeps it readable: ``3.2 s``, ``45.1 ms``, ``0.206 µs``."""
    for unit, scale in (("s", 1.0), ("ms", 1e-3)):
        if abs(seconds) >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-6:.3g} µs"
