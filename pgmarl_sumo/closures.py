"""Scheduled road closures: readers, validation and the closure mask at time t.

A :class:`Closure` closes one *target* — an edge id (a SUMO edge, or a grid
arc ``"r,c>r,c"``) or a SUMO lane id (``edge_0``) — during ``[begin_s,
end_s)``. Sources:

- SUMO rerouter additional files (:func:`read_rerouters`): every
  ``<closingReroute id=EDGE>`` / ``<closingLaneReroute id=LANE>`` inside
  ``<rerouter><interval begin=.. end=..>`` (begin defaults to 0, end to ∞);
- CSV schedules (:func:`read_csv`) with header ``target,begin_s,end_s``
  (an empty ``end_s`` is ∞);
- Python objects (:meth:`ClosureSchedule.from_objects`) and the CLI's
  ``--close EDGE@BEGIN:END`` (:func:`parse_close_option`).

On a network an edge counts as closed while a closure names it, or while
every fleet-usable lane of it is closed by lane closures. Closures of edges or
lanes the fleet cannot use are valid and change nothing.
:meth:`ClosureSchedule.apply` makes the topology's mask *equal* the schedule's
at t, so :class:`~pgmarl_sumo.potentials.Potentials` follows it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pgmarl_sumo.errors import InputError, read_xml
from pgmarl_sumo.sumo.adapter import SumoNetwork, config_files
from pgmarl_sumo.topology import Topology

CSV_FIELDS: tuple[str, ...] = ("target", "begin_s", "end_s")
_EDGE, _LANE, _IGNORED = 0, 1, 2


@dataclass(frozen=True)
class Closure:
    """Close ``target`` (edge or lane id) during ``[begin_s, end_s)`` seconds.

    ``source`` names where it came from (a file, ``--close``, ``python``) and
    is quoted in error messages.
    """

    target: str
    begin_s: float = 0.0
    end_s: float = math.inf
    source: str = "python"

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

    def active(self, t: float) -> bool:
        """Whether the closure holds at time ``t``."""
        return self.begin_s <= t < self.end_s


def _number(value: object, default: float, where: str, field: str) -> float:
    """``float(value)``; ``default`` for None or blank; else :class:`InputError`."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return default
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where}: {field}: not a number: {value!r}") from None


def read_rerouters(path: str | Path) -> list[Closure]:
    """Closures of every rerouter interval in a SUMO additional file (others: none)."""
    path = Path(path)
    root = read_xml(path)
    out = []
    for rerouter in root.iter("rerouter"):
        where = f"{path}: rerouter {rerouter.get('id', '?')!r}"
        for interval in rerouter.iter("interval"):
            begin = _number(interval.get("begin"), 0.0, where, "interval begin")
            end = _number(interval.get("end"), math.inf, where, "interval end")
            for el in interval:
                if el.tag in ("closingReroute", "closingLaneReroute"):
                    target = el.get("id")
                    if not target:
                        raise InputError(f"{where}: {el.tag} without id")
                    out.append(Closure(target, begin, end, str(path)))
    return out


def read_csv(path: str | Path) -> list[Closure]:
    """Closures from a CSV with header ``target,begin_s,end_s`` (empty end_s: ∞)."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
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


def load_closures(path: str | Path) -> ClosureSchedule:
    """A schedule from a ``.csv`` schedule or a ``.xml`` rerouter file."""
    path = Path(path)
    if path.suffix == ".csv":
        return ClosureSchedule(tuple(read_csv(path)))
    if path.suffix == ".xml":
        return ClosureSchedule(tuple(read_rerouters(path)))
    raise InputError(f"{path}: closures must be a .csv schedule or a .xml rerouter file")


def sumocfg_closures(cfg: str | Path) -> ClosureSchedule:
    """The rerouter closures of a ``.sumocfg``'s additional files."""
    files = config_files(cfg, "additional-files")
    return ClosureSchedule(tuple(c for f in files for c in read_rerouters(f)))


def parse_close_option(text: str) -> Closure:
    """A closure from ``TARGET@BEGIN:END`` (``--close``); END may be empty for ∞.

    >>> parse_close_option("E4F4@300:900")
    Closure(target='E4F4', begin_s=300.0, end_s=900.0, source='--close')
    """
    target, at, times = text.strip().rpartition("@")
    begin, colon, end = times.partition(":")
    if not (at and colon and target):
        raise InputError(f"--close: {text!r}: expected EDGE@BEGIN:END (seconds)")
    where = f"--close {text!r}"
    return Closure(target, _number(begin, 0.0, where, "BEGIN"),
                   _number(end, math.inf, where, "END"), "--close")


@dataclass(frozen=True)
class ResolvedSchedule:
    """A schedule bound to one network: numpy arrays for fast masks.

    ``kind`` per closure is edge (0), lane (1) or ignored (2); ``arc`` the arc
    index (-1 if ignored); ``slot`` the lane's position in the arc's usable lanes.
    """

    n_arcs: int
    n_lanes: np.ndarray
    begin: np.ndarray
    end: np.ndarray
    kind: np.ndarray
    arc: np.ndarray
    slot: np.ndarray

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
        """Sorted distinct finite times at which the closure set changes."""
        times = [t for c in self.closures for t in (c.begin_s, c.end_s) if math.isfinite(t)]
        return np.unique(np.array(times, dtype=np.float64))

    def active(self, t: float) -> tuple[Closure, ...]:
        """The closures holding at time ``t``."""
        return tuple(c for c in self.closures if c.active(t))

    def records(self) -> list[dict[str, object]]:
        """One dict per closure (target, begin_s, end_s, source), e.g. for a DataFrame."""
        return [{"target": c.target, "begin_s": c.begin_s, "end_s": c.end_s, "source": c.source}
                for c in self.closures]

    def resolve(self, network: SumoNetwork | Topology) -> ResolvedSchedule:
        """Bind to ``network``; an id it does not know raises :class:`InputError`."""
        topo = network.topology if isinstance(network, SumoNetwork) else network
        m, k = topo.n_arcs, len(self.closures)
        n_lanes = np.zeros(m, dtype=np.int64)
        if isinstance(network, SumoNetwork):
            for a, lanes in network.lanes.items():
                n_lanes[topo.arc_index(a)] = len(lanes)
        kind = np.full(k, _IGNORED, dtype=np.int64)
        arc = np.full(k, -1, dtype=np.int64)
        slot = np.zeros(k, dtype=np.int64)
        for i, c in enumerate(self.closures):
            kind[i], arc[i], slot[i] = _target(network, topo, c)
        return ResolvedSchedule(
            n_arcs=m,
            n_lanes=n_lanes,
            begin=np.array([c.begin_s for c in self.closures], dtype=np.float64),
            end=np.array([c.end_s for c in self.closures], dtype=np.float64),
            kind=kind,
            arc=arc,
            slot=slot,
        )

    def validate(self, network: SumoNetwork | Topology) -> ClosureSchedule:
        """Raise :class:`InputError` naming the source and id of an unknown target; else self."""
        self.resolve(network)
        return self

    def closed_mask(self, network: SumoNetwork | Topology, t: float) -> np.ndarray:
        """``(m,)`` arcs closed at time ``t``."""
        return self.resolve(network).closed_mask(t)

    def apply(self, network: SumoNetwork | Topology, t: float) -> np.ndarray:
        """Set the topology's closure mask to the schedule's at ``t``; returns changed arcs."""
        topo = network.topology if isinstance(network, SumoNetwork) else network
        return topo.set_closed(self.closed_mask(network, t))


def _target(network: SumoNetwork | Topology, topo: Topology, c: Closure) -> tuple[int, int, int]:
    try:
        return _EDGE, topo.arc_index(c.target), 0
    except KeyError:
        pass
    if isinstance(network, SumoNetwork):
        if c.target in network.lane_arc:
            return (_LANE, *network.lane_arc[c.target])
        if c.target in network.ignored_ids:
            return _IGNORED, -1, 0
        known = f"edge or lane of {network.net_file}"
    else:
        known = "arc of the topology"
    raise InputError(f"{c.source}: unknown edge or lane {c.target!r} (not an {known})")
