"""SUMO's closure formats: rerouter additional files and a ``.sumocfg``'s rerouters, and the closure
sources of ``run`` and ``sweep``.

:func:`read_rerouters` returns a :class:`~pgmarl_sumo.core.closures.Closure` for every
``closingReroute`` / ``closingLaneReroute`` inside a rerouter interval, as SUMO
reads them: times in any form SUMO accepts, intervals inline or in the rerouter's
``file=``, ``allow`` / ``disallow`` kept. Other rerouter actions are skipped, and
the rerouter's ``vTypes``, ``probability``, ``timeThreshold`` and ``off`` are not
modelled. ``docs/closures.md`` states the details.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from pgmarl_sumo.core.closures import Closure, ClosureSchedule, parse_close_option, read_csv
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.validation import MAX_SCENARIO_BYTES, MAX_TABLE_BYTES, read_xml
from pgmarl_sumo.sumo.adapter import config_files

CLOSING_TAGS: tuple[str, ...] = ("closingReroute", "closingLaneReroute")
#: Root elements of a SUMO additional file that holds rerouters.
ADDITIONAL_ROOTS: tuple[str, ...] = ("additional", "add")


def _time(value: str | None, default: float, where: str, field: str) -> float:
    """A SUMO time attribute in seconds; ``default`` when absent or blank."""
    if value is None or not value.strip():
        return default
    from sumolib.miscutils import parseTime  # sumolib loads where it is used

    try:
        return float(parseTime(value.strip()))
    except (TypeError, ValueError):
        raise InputError(f"{where}: {field}: not a time: {value!r}") from None


def _classes(el: ET.Element, attr: str, where: str) -> frozenset[str] | None:
    """The vehicle classes of ``allow``/``disallow``; unknown classes are errors."""
    value = el.get(attr)
    if value is None:
        return None
    classes = frozenset(value.split())
    import sumolib

    bad = sorted(c for c in classes if c != "all" and not sumolib.net.lane.is_vehicle_class(c))
    if bad:
        raise InputError(f"{where}: {el.tag} {el.get('id')!r}: {attr}: unknown vehicle class {bad[0]!r}")
    return classes


def _intervals(rerouter: ET.Element, path: Path, where: str, limit: int) -> list[ET.Element]:
    """The rerouter's inline intervals, then those of its ``file=`` definition file."""
    out = list(rerouter.iter("interval"))
    name = rerouter.get("file")
    if name:
        defs = Path(name) if Path(name).is_absolute() else path.parent / name
        if not defs.is_file():
            raise InputError(f"{where}: file: {defs} not found")
        out += list(read_xml(defs, "rerouter definition file", limit).iter("interval"))
    return out


def read_rerouters(path: str | Path) -> list[Closure]:
    """Closures of every rerouter interval in a user's rerouter file, an additional file (root
    ``<additional>``) of at most :data:`~pgmarl_sumo.core.validation.MAX_TABLE_BYTES`."""
    path = Path(path)
    root = read_xml(path, "closures file", MAX_TABLE_BYTES)
    if root.tag not in ADDITIONAL_ROOTS:
        raise InputError(f"{path}: not a rerouter file (root element <{root.tag}>, expected <additional>)")
    return _closures(root, path, MAX_TABLE_BYTES)


def _closures(root: ET.Element, path: Path, limit: int) -> list[Closure]:
    """Closures of every rerouter interval under ``root``, the XML of additional file ``path``."""
    out = []
    for rerouter in root.iter("rerouter"):
        where = f"{path}: rerouter {rerouter.get('id', '?')!r}"
        for interval in _intervals(rerouter, path, where, limit):
            begin = _time(interval.get("begin"), 0.0, where, "interval begin")
            end = _time(interval.get("end"), math.inf, where, "interval end")
            for el in interval:
                if el.tag not in CLOSING_TAGS:
                    continue
                target = el.get("id")
                if not target:
                    raise InputError(f"{where}: {el.tag} without id")
                out.append(Closure(target, begin, end, str(path), allow=_classes(el, "allow", where),
                                   disallow=_classes(el, "disallow", where)))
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
    return ClosureSchedule(tuple(c for f in files for c in _closures(
        read_xml(f, "additional file", MAX_SCENARIO_BYTES), f, MAX_SCENARIO_BYTES)))


def closure_source(entry: str | Path | Sequence[str], base: Path = Path(".")) -> tuple[Closure, ...] | None:
    """One source of runtime closures as ``run`` and ``sweep`` name it: ``"default"`` (None: the scenario's
    example schedule, see :class:`~pgmarl_sumo.sumo.config.RunConfig`), ``"none"``, a ``.csv`` schedule or
    ``.xml`` rerouter file (relative to ``base``), or a list of ``EDGE@BEGIN:END`` options."""
    if not isinstance(entry, str | Path):
        return tuple(parse_close_option(c) for c in entry)
    if entry == "default":
        return None
    if entry == "none":
        return ()
    return tuple(load_closures(base / entry))  # its reader names a file that is missing or unreadable
