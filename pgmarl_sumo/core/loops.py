"""Loop breaking shared by the grid and the SUMO executors: what an agent remembers of where it went.

A :class:`LoopMemory` keeps, per agent, the places (grid nodes or SUMO edges)
it went to — the last ``window`` of them, or (``window=None``) every one since
its target last changed — so an executor can refuse a move that closes a
loop. What to do instead is the executor's rule: the grid's loop breaker
takes the best-valued fresh move, the SUMO executor the broadcast next hop.

>>> memory = LoopMemory(window=None)
>>> memory.visit(0, 7, target=1); memory.seen(0, 7)
True
>>> memory.visit(0, 8, target=2); memory.seen(0, 7)  # a new target forgets the old leg
False
"""

from __future__ import annotations

from collections import deque


class LoopMemory:
    """Per agent: the places visited in the last ``window`` steps, or since the target changed."""

    def __init__(self, window: int | None = None) -> None:
        self.window = window
        self._places: dict[int, deque] = {}
        self._target: dict[int, int] = {}

    def _of(self, agent: int, target: int | None) -> deque:
        if self.window is None and target is not None and self._target.get(agent) != target:
            self._target[agent] = target
            self._places[agent] = deque()
        return self._places.setdefault(agent, deque(maxlen=self.window))

    def seen(self, agent: int, place: int, target: int | None = None) -> bool:
        """Whether ``agent`` went to ``place`` within its memory (for ``target``)."""
        return place in self._of(agent, target)

    def places(self, agent: int, target: int | None = None) -> set[int]:
        return set(self._of(agent, target))

    def visit(self, agent: int, place: int, target: int | None = None) -> None:
        """``agent`` goes to ``place`` (while heading for ``target``)."""
        self._of(agent, target).append(place)
