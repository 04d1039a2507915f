"""What a SUMO controller decides: plain records the episode loop applies through the simulator.

Arcs are Topology arc indices; a route starts with the arc the vehicle is on.
``choices`` counts the routing choices a decision embodies (the ``decisions``
metric).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Assign:
    """Give vehicle ``vehicle`` task ``task`` as its target (a controller that picks its own tasks)."""

    vehicle: int
    task: int
    choices: int = 0


@dataclass(frozen=True)
class Route:
    """Drive one of ``options`` (tried in order) to the target's edge, and with ``serve`` set the
    service stop there.

    The first option SUMO accepts (route and, with ``serve``, the stop) wins;
    if none does, the vehicle drops its target and parks. With ``replace`` the
    vehicle's current service stop is cancelled first (a re-plan, counted as a
    reroute).
    """

    vehicle: int
    options: tuple[tuple[int, ...], ...]
    serve: bool = True
    replace: bool = False
    choices: int = 1


@dataclass(frozen=True)
class Hop:
    """Drive ``route`` (a few edges ahead); serve the target if the route ends on its edge.

    If SUMO refuses the service stop there (the vehicle is already past the
    task point), drive ``detour`` instead, which avoids the task edge.
    """

    vehicle: int
    route: tuple[int, ...]
    detour: tuple[int, ...] = ()
    choices: int = 1


@dataclass(frozen=True)
class Park:
    """Drop the target (its service stop too) and park until dispatched again."""

    vehicle: int
    choices: int = 0


Decision = Assign | Route | Hop | Park
