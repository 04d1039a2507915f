"""Streets and edges of a SUMO network as a user names them: the ``edges`` listing, and ``street:``
closures expanded to every edge of a street.

A street is the set of edges sharing a ``name`` attribute in the net (OpenStreetMap imports and
netedit carry one), or, named by one edge id, that edge and its reverse (the edge from its end back
to its start), so ``street:`` closes both directions. :func:`edge_table` lists the non-internal
edges with their street names, lengths, lanes and whether the fleet may use them;
:func:`street_edges` resolves a name or id and refuses an unknown or ambiguous one with its
candidates; :func:`expand_streets` turns ``street:`` closures into edge closures.
``docs/closures.md`` describes the syntax.
"""

from __future__ import annotations

import difflib
import functools
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.adapter import FLEET_VCLASS, stamp

if TYPE_CHECKING:
    import pandas as pd

#: The prefix of a closure target naming a street: ``street:Main Street`` or ``street:E4F4``.
STREET = "street:"
#: Candidates an error message lists at most.
CANDIDATES = 6


@functools.lru_cache(maxsize=2)
def _net(net_file: Path, file_stamp: tuple):
    import sumolib

    return sumolib.net.readNet(str(net_file), withFoes=False)


def _edges(net_file: Path) -> list:
    return _net(Path(net_file), stamp(net_file)).getEdges(withInternal=False)


def _reverse(edge) -> str:
    """The id of the edge from ``edge``'s end back to its start ('' for a one-way street)."""
    back = [o for o in edge.getToNode().getOutgoing() if o.getToNode() == edge.getFromNode()]
    return back[0].getID() if back else ""


def edge_table(net_file: str | Path, vclass: str = FLEET_VCLASS,
               near: tuple[float, float] | None = None) -> pd.DataFrame:
    """One row per non-internal edge: edge, street (its ``name``, '' without), reverse (the opposite
    edge, '' one-way), length_m, lanes, fleet (a lane allows ``vclass``); with ``near`` (x, y in the
    net's metres) also distance_m to the edge's shape, nearest first."""
    import pandas as pd

    edges = _edges(Path(net_file))
    table = pd.DataFrame({
        "edge": [e.getID() for e in edges],
        "street": [e.getName() or "" for e in edges],
        "reverse": [_reverse(e) for e in edges],
        "length_m": [round(e.getLength(), 1) for e in edges],
        "lanes": [e.getLaneNumber() for e in edges],
        "fleet": [any(lane.allows(vclass) for lane in e.getLanes()) for e in edges],
    })
    if near is None:
        return table.sort_values("edge", ignore_index=True)
    point = np.asarray(near, dtype=float)
    table["distance_m"] = [round(_distance(point, np.asarray(e.getShape(), dtype=float)), 1) for e in edges]
    return table.sort_values(["distance_m", "edge"], ignore_index=True)


def _distance(point: np.ndarray, shape: np.ndarray) -> float:
    """Distance from ``point`` to the polyline ``shape`` (``(k, 2)``)."""
    a, b = shape[:-1], shape[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - point, axis=1)))


def _listing(names: list[str]) -> str:
    shown = ", ".join(repr(n) for n in names[:CANDIDATES])
    return shown + (f" and {len(names) - CANDIDATES} more" if len(names) > CANDIDATES else "")


def street_edges(net_file: str | Path, street: str) -> tuple[str, ...]:
    """The edge ids of ``street``: a street name of the net (exact, else the one name equal to it
    ignoring case) or an edge id with its reverse. :class:`InputError` for a name the net does not
    know (with similar names and ids) or one that names two streets."""
    edges = _edges(Path(net_file))
    by_id = {e.getID(): e for e in edges}
    named: dict[str, list[str]] = {}
    for e in edges:
        if e.getName():
            named.setdefault(e.getName(), []).append(e.getID())
    from_id = (street, *filter(None, [_reverse(by_id[street])])) if street in by_id else None
    if street in named:
        if from_id and set(from_id) != set(named[street]):
            raise InputError(f"street {street!r} is both an edge id and a street name; close the edge "
                             f"with {street}@… or rename the street")
        return tuple(sorted(named[street]))
    if from_id:
        return from_id
    folded = [n for n in named if n.casefold() == street.casefold()]
    if len(folded) == 1:
        return tuple(sorted(named[folded[0]]))
    if folded:
        raise InputError(f"street {street!r} is ambiguous: {_listing(sorted(folded))}")
    similar = difflib.get_close_matches(street, list(named) + list(by_id), n=CANDIDATES, cutoff=0.6)
    similar += [n for n in sorted(named) if street.casefold() in n.casefold() and n not in similar]
    hint = f"; similar: {_listing(similar)}" if similar else (
        "; its edges have no street names: give an edge id" if not named else "")
    raise InputError(f"street {street!r}: no street of that name nor edge of that id in {Path(net_file).name}"
                     f"{hint} (pgmarl-sumo edges lists them)")


def expand_streets(closures: tuple[Closure, ...], net_file: str | Path) -> tuple[Closure, ...]:
    """``closures`` with each ``street:`` target replaced by one closure per edge of the street (same
    times, source and classes); errors name the closure's source."""
    out: list[Closure] = []
    for c in closures:
        if not c.target.startswith(STREET):
            out.append(c)
            continue
        try:
            edges = street_edges(net_file, c.target.removeprefix(STREET).strip())
        except InputError as exc:
            raise InputError(f"{c.source}: {exc}") from None
        out += [replace(c, target=e) for e in edges]
    return tuple(out)
