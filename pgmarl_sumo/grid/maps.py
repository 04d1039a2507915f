"""The paper's grid world: ASCII maps, lattice topologies and scenarios.

A map is a list of equal-length rows, top to bottom; ``#`` is a barrier and
``.`` free. Cells are ``(row, col)``, zero-based. Free cells become nodes of a
lattice :class:`~pgmarl_sumo.core.topology.Topology` with ``x = col`` and
``y = rows - 1 - row`` (north is up), so barriers and the boundary are simply
missing arcs.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.topology import DIRECTION_VECTORS, Topology
from pgmarl_sumo.core.validation import MAX_MAP_SIDE, read_json

#: The default district: 10×10 with three continuous walls (the paper's Figure 1 style).
PAPER_MAP: tuple[str, ...] = (
    "..........",
    "..#.......",
    "..#...###.",
    "..#.......",
    "..#.......",
    "......#...",
    "......#...",
    ".####.#...",
    "......#...",
    "..........",
)


class ScenarioError(InputError):
    """A scenario (or map) that cannot be used; the message names the field."""


@dataclass(eq=False)
class GridMap:
    """An ASCII map and its lattice topology."""

    rows: tuple[str, ...]
    topology: Topology = field(init=False)
    node_of_cell: np.ndarray = field(init=False)
    cell_of_node: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.rows = tuple(self.rows)
        validate_map(self.rows)
        free = np.array([[ch == "." for ch in r] for r in self.rows], dtype=bool)
        h, w = free.shape
        self.node_of_cell = np.full((h, w), -1, dtype=np.int64)
        cells = np.argwhere(free)
        self.node_of_cell[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
        self.cell_of_node = cells
        xy = np.column_stack([cells[:, 1], h - 1 - cells[:, 0]]).astype(float)
        dir_arc = np.full((len(cells), 4), -1, dtype=np.int64)
        src, dst, ids = [], [], []
        for d, (dx, dy) in enumerate(DIRECTION_VECTORS):
            r2, c2 = cells[:, 0] - dy, cells[:, 1] + dx
            inside = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
            ok = inside.copy()
            ok[inside] = free[r2[inside], c2[inside]]
            for i in np.flatnonzero(ok):
                dir_arc[i, d] = len(src)
                src.append(i)
                dst.append(self.node_of_cell[r2[i], c2[i]])
                ids.append(f"{cells[i, 0]},{cells[i, 1]}>{r2[i]},{c2[i]}")
        self.topology = Topology(
            node_ids=tuple(f"{r},{c}" for r, c in cells),
            xy=xy,
            arc_src=np.array(src, dtype=np.int64),
            arc_dst=np.array(dst, dtype=np.int64),
            arc_ids=tuple(ids),
            arc_length=np.ones(len(src)),
            dir_arc=dir_arc,
        )

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), len(self.rows[0])

    def nodes(self, cells: np.ndarray) -> np.ndarray:
        """Node index of each ``(row, col)``; -1 for barriers."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        return self.node_of_cell[cells[:, 0], cells[:, 1]]


def validate_map(rows: tuple[str, ...] | list[str]) -> None:
    """Raise :class:`ScenarioError` unless ``rows`` is a non-empty rectangle of ``.``/``#``."""
    if not isinstance(rows, (list, tuple)) or not rows or not all(isinstance(r, str) for r in rows):
        raise ScenarioError("map: must be a non-empty list of strings")
    if len({len(r) for r in rows}) != 1 or not rows[0]:
        raise ScenarioError("map: rows must be non-empty and of equal length")
    bad = set("".join(rows)) - {".", "#"}
    if bad:
        raise ScenarioError(f"map: unknown character(s) {''.join(sorted(bad))!r} (use '.' and '#')")


@dataclass(frozen=True)
class Scenario:
    """One test case: a map, agent start cells and task cells (``(row, col)`` arrays)."""

    map: tuple[str, ...]
    agents: np.ndarray
    tasks: np.ndarray

    def to_json(self) -> dict:
        return {"map": list(self.map), "agents": self.agents.tolist(), "tasks": self.tasks.tolist()}

    def bounds(self) -> tuple[float, float]:
        """``(total moves, makespan)`` no execution can beat
        (:func:`pgmarl_sumo.allocation.bounds.fleet_bounds`; NaN past its task limit)."""
        from pgmarl_sumo.allocation.bounds import MAX_TASKS, fleet_bounds

        if len(self.tasks) > MAX_TASKS:
            return math.nan, math.nan
        from pgmarl_sumo.allocation.routing import distances_to  # scipy loads where it is used

        grid = GridMap(self.map)
        dist = distances_to(grid.topology.graph(), grid.nodes(self.tasks), unweighted=True)
        return fleet_bounds(dist[:, grid.nodes(self.agents)].T, dist[:, grid.nodes(self.tasks)].T)


def check_scenario(scenario: Scenario, grid: GridMap) -> None:
    """Raise :class:`ScenarioError` naming the field if the scenario is unusable."""
    h, w = grid.shape
    for name in ("agents", "tasks"):
        cells = getattr(scenario, name)
        if cells.ndim != 2 or cells.shape[1] != 2 or len(cells) == 0:
            raise ScenarioError(f"{name}: must be a non-empty list of [row, col] pairs")
        for k, (r, c) in enumerate(cells):
            if not (0 <= r < h and 0 <= c < w):
                raise ScenarioError(f"{name}[{k}]: cell ({r}, {c}) is off the {h}x{w} map")
            if grid.node_of_cell[r, c] < 0:
                raise ScenarioError(f"{name}[{k}]: cell ({r}, {c}) is a barrier")
    all_cells = [tuple(c) for c in np.vstack([scenario.agents, scenario.tasks]).tolist()]
    seen: dict[tuple[int, int], str] = {}
    labels = [f"agents[{i}]" for i in range(len(scenario.agents))]
    labels += [f"tasks[{i}]" for i in range(len(scenario.tasks))]
    for label, cell in zip(labels, all_cells, strict=True):
        if cell in seen:
            raise ScenarioError(f"{label}: cell {cell} duplicates {seen[cell]}")
        seen[cell] = label
    from pgmarl_sumo.allocation.routing import distances_to

    dist = distances_to(grid.topology.graph(), grid.nodes(scenario.tasks), unweighted=True)
    starts = grid.nodes(scenario.agents)
    for k in range(len(scenario.tasks)):
        if not np.isfinite(dist[k, starts]).any():
            raise ScenarioError(f"tasks[{k}]: cell {tuple(scenario.tasks[k].tolist())} is unreachable")


def sample_scenario(
    grid: GridMap, n_agents: int, n_tasks: int, rng: np.random.Generator
) -> Scenario:
    """Agents and tasks on distinct free cells, every task reachable from some agent.

    Cells are drawn from the largest strongly connected region, so every draw
    is valid on maps with isolated pockets too.
    """
    pool = grid.topology.largest_component()
    if pool.size < n_agents + n_tasks:
        raise ScenarioError(
            f"map: {pool.size} connected free cells cannot hold {n_agents} agents and {n_tasks} tasks"
        )
    pick = rng.choice(pool, size=n_agents + n_tasks, replace=False)
    cells = grid.cell_of_node[pick]
    return Scenario(grid.rows, cells[:n_agents].copy(), cells[n_agents:].copy())


def random_map(
    shape: tuple[int, int], n_walls: int, rng: np.random.Generator, max_len: int | None = None
) -> tuple[str, ...]:
    """A map with ``n_walls`` straight continuous walls of random length and orientation."""
    h, w = shape
    cells = np.zeros((h, w), dtype=bool)
    max_len = max_len or max(2, min(h, w) * 3 // 5)
    for _ in range(n_walls):
        length = int(rng.integers(2, max_len + 1))
        if rng.random() < 0.5:
            r, c = int(rng.integers(0, h)), int(rng.integers(0, max(1, w - length + 1)))
            cells[r, c : c + length] = True
        else:
            r, c = int(rng.integers(0, max(1, h - length + 1))), int(rng.integers(0, w))
            cells[r : r + length, c] = True
    return tuple("".join("#" if b else "." for b in row) for row in cells)


def _reject_constant(name: str) -> None:
    raise ValueError(f"{name} is not a number JSON allows")


def _cells(value: object, name: str) -> np.ndarray:
    """``[[row, col], …]`` of plain JSON integers (no floats, no booleans) as an ``(n, 2)`` array."""
    ok = isinstance(value, list) and all(
        isinstance(p, list) and len(p) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < MAX_MAP_SIDE for v in p)
        for p in value)
    if not ok:
        raise ScenarioError(f"{name}: must be a list of [row, col] pairs of integers 0 to {MAX_MAP_SIDE - 1}")
    return np.array(value, dtype=np.int64).reshape(-1, 2)


def load_scenarios(path: str | Path) -> list[Scenario]:
    """Read and validate a scenario JSON file; errors name the scenario index and field.

    Files over :data:`~pgmarl_sumo.core.validation.MAX_INPUT_BYTES`, JSON nested
    deeper than :data:`~pgmarl_sumo.core.validation.MAX_JSON_DEPTH`, ``NaN`` or
    ``Infinity``, maps with a side over :data:`~pgmarl_sumo.core.validation.MAX_MAP_SIDE`
    and cells that are not plain integers are refused.
    """
    path = Path(path)
    try:
        data = read_json(path, "scenario file", parse_constant=_reject_constant)
    except InputError as exc:
        raise ScenarioError(str(exc)) from None
    items = data.get("scenarios") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise ScenarioError(f"{path}: 'scenarios' must be a non-empty list")
    out = []
    for i, item in enumerate(items):
        try:
            if not isinstance(item, dict):
                raise ScenarioError("must be an object with map, agents, tasks")
            missing = {"map", "agents", "tasks"} - set(item)
            if missing:
                raise ScenarioError(f"{sorted(missing)[0]}: missing")
            extra = set(item) - {"map", "agents", "tasks"}
            if extra:
                raise ScenarioError(f"{sorted(extra)[0]}: unknown field")
            validate_map(item["map"])
            if max(len(item["map"]), len(item["map"][0])) > MAX_MAP_SIDE:
                raise ScenarioError(f"map: sides over {MAX_MAP_SIDE} are not supported")
            arrays = {name: _cells(item[name], name) for name in ("agents", "tasks")}
            scenario = Scenario(tuple(item["map"]), arrays["agents"], arrays["tasks"])
            check_scenario(scenario, GridMap(scenario.map))
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: scenario {i}: {exc}") from None
        out.append(scenario)
    return out


def scenarios_json(scenarios: list[Scenario]) -> str:
    """The scenario file text for ``scenarios`` (the format :func:`load_scenarios` reads)."""
    return json.dumps({"scenarios": [s.to_json() for s in scenarios]}, indent=1)
