"""Inspection tasks and depots on a SUMO network: seeded sampling or a CSV file.

A task is a point on an edge (``edge``, ``pos`` metres from its start) that a
fleet vehicle must stop at for ``service_s`` seconds, known from ``release_s``
seconds after the episode's begin. Task CSV header:
``task_id,edge,pos,service_s[,release_s]`` (no ``release_s``: all at 0).
Sampled tasks and depots lie on distinct fleet-usable edges of the largest
strongly connected part of the network (closures at t = 0 applied), at 20–80 %
of the edge length; :mod:`pgmarl_sumo.sumo.arrivals` draws tasks that arrive.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.validation import MAX_TABLE_BYTES, read_text
from pgmarl_sumo.sumo.adapter import SumoNetwork, vclass_advice

TASK_FIELDS: tuple[str, ...] = ("task_id", "edge", "pos", "service_s")
#: Tasks closer than this to either end of their edge are moved inwards (m).
EDGE_MARGIN_M = 5.0


@dataclass(frozen=True)
class Task:
    """One inspection point."""

    task_id: str
    edge: str
    pos: float
    service_s: float
    release_s: float = 0.0
    """When the task becomes known, in seconds after the episode's begin."""


def usable_arcs(network: SumoNetwork) -> np.ndarray:
    """Open arcs of the largest strongly connected component (line graph of turns)."""
    from scipy.sparse.csgraph import connected_components

    topo = network.topology
    open_ = ~topo.closed
    succ = network.successors.multiply(open_[None, :]).multiply(open_[:, None]).tocsr()
    succ.eliminate_zeros()  # csgraph reads a stored zero as a connection
    _, label = connected_components(succ, directed=True, connection="strong")
    label = np.where(open_, label, -1)
    if not (label >= 0).any():
        raise InputError(f"network {network.net_file}: every fleet-usable edge is closed at t = 0")
    biggest = np.bincount(label[label >= 0]).argmax()
    return np.flatnonzero(label == biggest)


def _census(network: SumoNetwork, n_strong: int) -> str:
    """Why few edges are usable: the counts at each filter, and a vClass hint."""
    import sumolib

    net = sumolib.net.readNet(str(network.net_file), withFoes=False)
    return (f"of its {len(net.getEdges(withInternal=False))} edges, {network.topology.n_arcs} allow "
            f"vClass {network.vclass!r}, {n_strong} of those lie in the largest strongly connected part "
            f"(turns allowed for {network.vclass!r}, closures at the start applied), and points need "
            f"edges longer than {2 * EDGE_MARGIN_M:g} m not taken by tasks or other depots; "
            f"{vclass_advice(net, network.vclass)}")


def sample_points(
    network: SumoNetwork, count: int, rng: np.random.Generator, exclude: set[str] = frozenset()
) -> list[tuple[str, float]]:
    """``count`` (edge, pos) points on distinct usable edges, none in ``exclude``."""
    topo = network.topology
    strong = usable_arcs(network)
    arcs = [a for a in strong if topo.arc_ids[a] not in exclude and topo.arc_length[a] > 2 * EDGE_MARGIN_M]
    if len(arcs) < count:
        raise InputError(f"{network.net_file}: only {len(arcs)} usable edges for {count} points "
                         f"({_census(network, strong.size)})")
    pick = rng.choice(np.array(arcs), size=count, replace=False)
    frac = rng.uniform(0.2, 0.8, size=count)
    return [(topo.arc_ids[a], round(float(f * topo.arc_length[a]), 2))
            for a, f in zip(pick, frac, strict=True)]


def sample_tasks(
    network: SumoNetwork, count: int, rng: np.random.Generator, service_s: float = 30.0,
    exclude: set[str] = frozenset(),
) -> list[Task]:
    """``count`` seeded tasks (ids ``t0``, ``t1``, …)."""
    return [Task(f"t{i}", e, p, service_s)
            for i, (e, p) in enumerate(sample_points(network, count, rng, exclude))]


def read_tasks(path: str | Path, network: SumoNetwork) -> list[Task]:
    """Read a tasks CSV (at most :data:`~pgmarl_sumo.core.validation.MAX_TABLE_BYTES`); errors name the
    file, row and field."""
    path = Path(path)
    text = read_text(path, "tasks file", MAX_TABLE_BYTES)
    try:
        reader = csv.DictReader(io.StringIO(text, newline=""))
        missing = set(TASK_FIELDS) - set(reader.fieldnames or [])
        if missing:
            raise InputError(f"{path}: header: missing column {sorted(missing)[0]!r}")
        rows = list(reader)
    except csv.Error as exc:
        raise InputError(f"{path}: unreadable CSV ({exc})") from None
    if not rows:
        raise InputError(f"{path}: no tasks")
    topo, tasks, seen = network.topology, [], set()
    for i, row in enumerate(rows, start=2):
        where = f"{path}: line {i}"
        tid, edge = (row["task_id"] or "").strip(), (row["edge"] or "").strip()
        if not tid or tid in seen:
            raise InputError(f"{where}: task_id: {'duplicate' if tid else 'empty'} {tid!r}")
        seen.add(tid)
        if edge not in network.lanes:
            raise InputError(f"{where}: edge: {edge!r} is not an edge the fleet can use")
        try:
            pos, service = float(row["pos"]), float(row["service_s"])
        except (TypeError, ValueError):
            raise InputError(f"{where}: pos/service_s: not a number") from None
        try:
            release = float(row.get("release_s") or 0.0)
        except ValueError:
            raise InputError(f"{where}: release_s: not a number") from None
        length = topo.arc_length[topo.arc_index(edge)]
        if not 0 <= pos <= length:
            raise InputError(f"{where}: pos: {pos:g} is outside edge {edge!r} (length {length:.1f} m)")
        if not 0 <= service < math.inf:
            raise InputError(f"{where}: service_s: must be a finite number ≥ 0, not {service:g}")
        if not 0 <= release < math.inf:
            raise InputError(f"{where}: release_s: must be a finite number ≥ 0, not {release:g}")
        pos = float(np.clip(pos, min(EDGE_MARGIN_M, length / 2), max(length - EDGE_MARGIN_M, length / 2)))
        tasks.append(Task(tid, edge, pos, service, release))
    return tasks
