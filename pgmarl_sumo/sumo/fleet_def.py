"""The fleet's definition from the user: depots (``--depots``) and a SUMO vType file (``--vtype-file``)."""

from __future__ import annotations

from pathlib import Path

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.validation import read_xml
from pgmarl_sumo.sumo.adapter import SumoNetwork


def split_depots(text: str) -> tuple[tuple[str, float | None], ...]:
    """``EDGE[:POS],…`` → (edge, pos or None) pairs; edge ids may contain ``-`` and ``#``."""
    out = []
    for i, item in enumerate(p.strip() for p in text.split(",")):
        edge, _, pos = item.partition(":")
        try:
            out.append((edge, float(pos) if pos else None))
        except ValueError:
            raise InputError(f"--depots: depot {i}: position {pos!r} is not a number") from None
    return tuple(out)


def check_depots(depots, network: SumoNetwork) -> tuple[tuple[str, float], ...]:
    """(edge, pos) start points on fleet-usable edges; a missing pos is the middle of the edge."""
    topo, out = network.topology, []
    for i, (edge, pos) in enumerate(depots):
        where = f"--depots: depot {i}"
        if edge not in network.lanes:
            raise InputError(f"{where}: {edge!r} is not an edge the fleet ({network.vclass}) can use")
        length = float(topo.arc_length[topo.arc_index(edge)])
        pos = length / 2 if pos is None else float(pos)
        if not 0 <= pos <= length:
            raise InputError(f"{where}: position {pos:g} is outside {edge!r} (length {length:.1f} m)")
        out.append((edge, pos))
    return tuple(out)


def read_vtype(path: str | Path) -> tuple[str, str]:
    """(id, vClass) of the one ``<vType>`` in a SUMO additional file."""
    path = Path(path)
    vtypes = list(read_xml(path, "vType file").iter("vType"))
    if len(vtypes) != 1:
        raise InputError(f"{path}: vType: the file must define exactly one vType, found {len(vtypes)}")
    vtype = vtypes[0]
    if not vtype.get("id"):
        raise InputError(f"{path}: vType: missing id")
    return vtype.get("id"), vtype.get("vClass", "passenger")
