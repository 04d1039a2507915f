"""Scheduled road closures: the schedule, its readers and the closure mask at time t.

A :class:`Closure` closes one *target* — an edge id (a SUMO edge, or a grid arc
``"r,c>r,c"``) or a lane id (``edge_0``) — during ``[begin_s, end_s)`` seconds,
for every vehicle or, with ``allow`` / ``disallow``, partially. Sources here: CSV
schedules (:func:`read_csv`), Python objects (:meth:`ClosureSchedule.from_objects`)
and ``--close`` (:func:`parse_close_option`); SUMO's rerouter files are read by
:mod:`pgmarl_sumo.sumo.rerouters`. :meth:`ClosureSchedule.apply` makes a topology's
mask *equal* the schedule's at t (an edge is closed while a closure names it or all
its fleet lanes are closed); a runner applies it at the first step at or after each
change time (compare with ``>=``, never ``==``), following the schedule with a
:class:`ScheduleCursor`, whose cost is linear in the schedule. Simulator-independent: a network
with lanes describes them through ``lane_map()`` (:class:`LaneMap`).
``docs/closures.md`` states the semantics.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.core.validation import MAX_TABLE_BYTES, read_text

CSV_FIELDS: tuple[str, ...] = ("target", "begin_s", "end_s")
_EDGE, _LANE, _IGNORED = 0, 1, 2


def _classes(value: Iterable[str] | str | None) -> frozenset[str] | None:
    """A frozenset of vehicle classes from an iterable or a space-separated string."""
    if value is None:
        return None
    return frozenset(value.split() if isinstance(value, str) else value)


@dataclass(frozen=True)
class Closure:
    """Close ``target`` (edge or lane id) during ``[begin_s, end_s)`` seconds.

    ``source`` names where it came from (a file, ``--close``, ``python``) and
    is quoted in error messages. ``allow`` / ``disallow`` (vehicle classes, a
    set or a space-separated string; at most one) make it partial; neither
    closes the target for every vehicle.
    """

    target: str
    begin_s: float = 0.0
    end_s: float = math.inf
    source: str = "python"
    allow: frozenset[str] | None = None
    disallow: frozenset[str] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.target, str) or not self.target:
            raise InputError(f"{self.source}: closure target must be a non-empty edge or lane id")
        if math.isnan(self.begin_s) or math.isnan(self.end_s) or not math.isfinite(self.begin_s):
            raise InputError(
                f"{self.source}: closure of {self.target!r}: begin_s/end_s must be numbers"
            )
        if self.end_s <= self.begin_s:
            raise InputError(
                f"{self.source}: closure of {self.target!r}: end_s ({self.end_s:g}) "
                f"must exceed begin_s ({self.begin_s:g})"
            )
        if self.allow is not None and self.disallow is not None:
            raise InputError(f"{self.source}: closure of {self.target!r}: give allow or disallow, not both")
        object.__setattr__(self, "allow", _classes(self.allow))
        object.__setattr__(self, "disallow", _classes(self.disallow))

    def active(self, t: float) -> bool:
        """Whether the closure holds at time ``t``."""
        return self.begin_s <= t < self.end_s

    def closes(self, vclass: str | None) -> bool:
        """Whether it closes the target to ``vclass`` (None: to every vehicle).

        >>> Closure("E", allow="authority emergency").closes("delivery")
        True
        >>> Closure("E", disallow="passenger").closes("delivery")
        False
        """
        if vclass is None:
            return True
        if self.allow is not None:
            return not ({vclass, "all"} & self.allow)
        if self.disallow is not None:
            return bool({vclass, "all"} & self.disallow)
        return True


def _number(value: object, default: float, where: str, field: str) -> float:
    """``float(value)``; ``default`` for None or blank; else :class:`InputError`."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return default
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where}: {field}: not a number: {value!r}") from None


def read_csv(path: str | Path) -> list[Closure]:
    """Closures from a CSV with header ``target,begin_s,end_s`` (empty end_s: ∞), at most
    :data:`~pgmarl_sumo.core.validation.MAX_TABLE_BYTES` long."""
    path = Path(path)
    text = read_text(path, "closures file", MAX_TABLE_BYTES)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputError(f"{path}: unreadable CSV ({exc})") from None
    header = [h.strip() for h in rows[0]] if rows else []
    if tuple(header) != CSV_FIELDS:
        raise InputError(f"{path}: header must be {','.join(CSV_FIELDS)}, not {','.join(header)!r}")
    out = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        where = f"{path}: line {line}"
        if len(row) != 3:
            raise InputError(f"{where}: expected 3 fields (target,begin_s,end_s), got {len(row)}")
        target, begin, end = (cell.strip() for cell in row)
        out.append(Closure(target, _number(begin, 0.0, where, "begin_s"),
                           _number(end, math.inf, where, "end_s"), str(path)))
    return out


def parse_close_option(text: str) -> Closure:
    """A closure from ``TARGET@BEGIN:END`` (``--close``); END may be empty for ∞.

    Ids may hold ``-`` and ``#`` (OpenStreetMap ids such as ``-219816216#0``).

    >>> parse_close_option("E4F4@300:900")
    Closure(target='E4F4', begin_s=300.0, end_s=900.0, source='--close', allow=None, disallow=None)
    """
    target, at, times = text.strip().rpartition("@")
    begin, colon, end = times.partition(":")
    if not (at and colon and target):
        raise InputError(f"--close: {text!r}: expected EDGE@BEGIN:END (seconds)")
    where = f"--close {text!r}"
    return Closure(target, _number(begin, 0.0, where, "BEGIN"),
                   _number(end, math.inf, where, "END"), "--close")


@dataclass(frozen=True)
class LaneMap:
    """How a network's lane ids map onto its topology's arcs (for lane closures).

    Attributes:
        n_lanes: ``(m,)`` fleet-usable lanes per arc.
        lane_arc: per fleet-usable lane id, ``(arc index, position among the arc's usable lanes)``.
        ignored: edge and lane ids of the network the fleet cannot use.
        vclass: the fleet's vehicle class, against which partial closures are judged.
        label: what a valid id is, for error messages (``"edge or lane of x.net.xml"``).
    """

    n_lanes: np.ndarray
    lane_arc: Mapping[str, tuple[int, int]]
    ignored: frozenset[str]
    vclass: str | None
    label: str


class LanedNetwork(Protocol):
    """A network with lanes: its topology and how its lanes map onto it."""

    @property
    def topology(self) -> Topology: ...

    def lane_map(self) -> LaneMap: ...


Network = LanedNetwork | Topology


def _bind(network: Network) -> tuple[Topology, LaneMap]:
    """The topology and lane map of ``network`` (a bare topology has no lanes)."""
    if isinstance(network, Topology):
        return network, LaneMap(np.zeros(network.n_arcs, dtype=np.int64), {}, frozenset(), None,
                                "arc of the topology")
    return network.topology, network.lane_map()


@dataclass(frozen=True)
class ResolvedSchedule:
    """A schedule bound to one network: numpy arrays for fast masks.

    ``kind`` per closure is edge (0), lane (1) or ignored (2); ``arc`` the arc
    index (-1 if ignored); ``slot`` the lane's position in the arc's usable lanes;
    ``target`` the index of its target among ``targets`` (the distinct ones, in
    order of first appearance).
    """

    n_arcs: int
    n_lanes: np.ndarray
    begin: np.ndarray
    end: np.ndarray
    kind: np.ndarray
    arc: np.ndarray
    slot: np.ndarray
    target: np.ndarray
    targets: tuple[str, ...]

    def closed_mask(self, t: float) -> np.ndarray:
        """``(m,)`` arcs closed at time ``t``."""
        act = (self.begin <= t) & (t < self.end)
        mask = np.zeros(self.n_arcs, dtype=bool)
        mask[self.arc[act & (self.kind == _EDGE)]] = True
        lane = act & (self.kind == _LANE)
        if lane.any():
            width = int(self.n_lanes.max()) + 1
            pairs = np.unique(self.arc[lane] * width + self.slot[lane])
            closed_lanes = np.bincount(pairs // width, minlength=self.n_arcs)
            mask |= (self.n_lanes > 0) & (closed_lanes >= self.n_lanes)
        return mask


class ScheduleCursor:
    """A resolved schedule followed through non-decreasing times: which targets it closes and the closure
    mask, kept up to date as closures start and end.

    Each closure starts and ends once, found by binary search in its begin- and end-sorted orders, so
    following a whole schedule costs time linear in its size (and in the arcs its changes touch), where
    recomputing the active set at every change would cost its size times the number of changes.
    """

    def __init__(self, schedule: ResolvedSchedule) -> None:
        self.schedule = schedule
        self._by_begin = np.argsort(schedule.begin, kind="stable")
        self._by_end = np.argsort(schedule.end, kind="stable")
        self._begins, self._ends = schedule.begin[self._by_begin], schedule.end[self._by_end]
        self._started = self._ended = 0
        self._t = -math.inf
        width = int(schedule.n_lanes.max(initial=0)) + 1
        self._width = width
        self._per_target = np.zeros(len(schedule.targets), dtype=np.int64)
        self._per_arc = np.zeros(schedule.n_arcs, dtype=np.int64)
        self._per_lane = np.zeros(schedule.n_arcs * width, dtype=np.int64)
        self._closed_lanes = np.zeros(schedule.n_arcs, dtype=np.int64)
        self.mask = np.zeros(schedule.n_arcs, dtype=bool)
        """``(m,)`` arcs closed at the last time advanced to."""

    def advance(self, t: float) -> tuple[list[str], list[str]]:
        """Move to time ``t`` (not before the last); returns the targets that became closed and those that
        opened again, each sorted."""
        if t < self._t:
            raise ValueError(f"a schedule cursor only moves forward: {t:g} is before {self._t:g}")
        self._t = t
        s = self.schedule
        started = self._by_begin[self._started:int(np.searchsorted(self._begins, t, side="right"))]
        ended = self._by_end[self._ended:int(np.searchsorted(self._ends, t, side="right"))]
        self._started += started.size
        self._ended += ended.size
        if not (started.size or ended.size):
            return [], []
        touched = np.unique(s.target[np.concatenate([started, ended])])
        before = self._per_target[touched] > 0
        np.add.at(self._per_target, s.target[started], 1)
        np.add.at(self._per_target, s.target[ended], -1)
        after = self._per_target[touched] > 0
        self._count(started, 1)
        self._count(ended, -1)
        names = np.array(s.targets, dtype=object)
        return sorted(names[touched[after & ~before]]), sorted(names[touched[before & ~after]])

    def _count(self, closures: np.ndarray, sign: int) -> None:
        """Add ``sign`` for each of ``closures`` to its arc's or lane's count, and update the mask there."""
        s = self.schedule
        edge = closures[s.kind[closures] == _EDGE]
        lane = closures[s.kind[closures] == _LANE]
        np.add.at(self._per_arc, s.arc[edge], sign)
        flat = s.arc[lane] * self._width + s.slot[lane]
        slots = np.unique(flat)
        was = self._per_lane[slots] > 0
        np.add.at(self._per_lane, flat, sign)
        now = self._per_lane[slots] > 0
        np.add.at(self._closed_lanes, slots[now & ~was] // self._width, 1)
        np.add.at(self._closed_lanes, slots[was & ~now] // self._width, -1)
        arcs = np.unique(np.concatenate([s.arc[edge], slots // self._width]))
        self.mask[arcs] = (self._per_arc[arcs] > 0) | (
            (s.n_lanes[arcs] > 0) & (self._closed_lanes[arcs] >= s.n_lanes[arcs]))


@dataclass(frozen=True)
class ClosureSchedule:
    """An ordered collection of closures (possibly overlapping)."""

    closures: tuple[Closure, ...] = ()

    def __iter__(self) -> Iterator[Closure]:
        return iter(self.closures)

    def __len__(self) -> int:
        return len(self.closures)

    def __add__(self, other: ClosureSchedule) -> ClosureSchedule:
        return ClosureSchedule(self.closures + tuple(other))

    @classmethod
    def from_objects(
        cls, items: Iterable[Closure | tuple | Mapping], source: str = "python"
    ) -> ClosureSchedule:
        """From :class:`Closure` objects, ``(target, begin_s[, end_s])`` tuples or
        mappings with keys ``target``, ``begin_s``, ``end_s`` (unknown keys are errors)."""
        out = []
        for i, item in enumerate(items):
            where = f"{source}[{i}]"
            if isinstance(item, Closure):
                out.append(item)
                continue
            if isinstance(item, tuple) and 1 <= len(item) <= 3:
                item = dict(zip(CSV_FIELDS, item, strict=False))
            if not isinstance(item, Mapping) or "target" not in item or set(item) - set(CSV_FIELDS):
                raise InputError(f"{where}: expected a Closure, a (target, begin_s, end_s) tuple "
                                 f"or a mapping with keys {', '.join(CSV_FIELDS)}")
            out.append(Closure(str(item["target"]),
                               _number(item.get("begin_s"), 0.0, where, "begin_s"),
                               _number(item.get("end_s"), math.inf, where, "end_s"), where))
        return cls(tuple(out))

    def change_times(self) -> np.ndarray:
        """Sorted distinct finite times (s, fractional allowed) at which the closure set changes."""
        times = [t for c in self.closures for t in (c.begin_s, c.end_s) if math.isfinite(t)]
        return np.unique(np.array(times, dtype=np.float64))

    def active(self, t: float) -> tuple[Closure, ...]:
        """The closures holding at time ``t`` (``begin_s <= t < end_s``)."""
        return tuple(c for c in self.closures if c.active(t))

    def records(self) -> list[dict[str, object]]:
        """One dict per closure (target, begin_s, end_s, source, allow, disallow), e.g. for a
        DataFrame; allow/disallow are space-separated classes, empty when not given."""
        return [{"target": c.target, "begin_s": c.begin_s, "end_s": c.end_s, "source": c.source,
                 "allow": " ".join(sorted(c.allow or ())), "disallow": " ".join(sorted(c.disallow or ()))}
                for c in self.closures]

    def resolve(self, network: Network) -> ResolvedSchedule:
        """Bind to ``network``; an id it does not know raises :class:`InputError`.

        A closure that does not close out the network's fleet vClass is ignored.
        """
        topo, lanes = _bind(network)
        k = len(self.closures)
        kind = np.full(k, _IGNORED, dtype=np.int64)
        arc = np.full(k, -1, dtype=np.int64)
        slot = np.zeros(k, dtype=np.int64)
        codes: dict[str, int] = {}
        target = np.array([codes.setdefault(c.target, len(codes)) for c in self.closures], dtype=np.int64)
        for i, c in enumerate(self.closures):
            found = _target(topo, lanes, c)
            if c.closes(lanes.vclass):
                kind[i], arc[i], slot[i] = found
        return ResolvedSchedule(
            n_arcs=topo.n_arcs,
            n_lanes=lanes.n_lanes,
            begin=np.array([c.begin_s for c in self.closures], dtype=np.float64),
            end=np.array([c.end_s for c in self.closures], dtype=np.float64),
            kind=kind,
            arc=arc,
            slot=slot,
            target=target,
            targets=tuple(codes),
        )

    def validate(self, network: Network) -> ClosureSchedule:
        """Raise :class:`InputError` naming the source and id of an unknown target; else self."""
        self.resolve(network)
        return self

    def closed_mask(self, network: Network, t: float) -> np.ndarray:
        """``(m,)`` arcs closed at time ``t``."""
        return self.resolve(network).closed_mask(t)

    def apply(self, network: Network, t: float) -> np.ndarray:
        """Set the topology's closure mask to the schedule's at ``t``; returns changed arcs."""
        topo = network if isinstance(network, Topology) else network.topology
        return topo.set_closed(self.closed_mask(network, t))


def _target(topo: Topology, lanes: LaneMap, c: Closure) -> tuple[int, int, int]:
    """(kind, arc, slot) of a closure's target; :class:`InputError` if unknown."""
    try:
        return _EDGE, topo.arc_index(c.target), 0
    except KeyError:
        pass
    if c.target in lanes.lane_arc:
        return (_LANE, *lanes.lane_arc[c.target])
    if c.target in lanes.ignored:
        return _IGNORED, -1, 0
    raise InputError(f"{c.source}: unknown edge or lane {c.target!r} (not an {lanes.label})")
