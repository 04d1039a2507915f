"""SUMO network → :class:`~pgmarl_sumo.core.topology.Topology` (the graph adapter).

:func:`load_network` reads a ``.net.xml`` (or the net-file of a ``.sumocfg``) with
:func:`sumolib.net.readNet` and keeps what the fleet can drive: arcs are the
non-internal edges with a lane for the fleet's vClass (:data:`FLEET_VCLASS` unless
told), nodes the junctions they touch at their SUMO coordinates. Each junction's
outgoing arcs are matched to N, S, W, E by angle (:func:`assign_directions`: at
most one arc per direction, each within 90°, the most arcs then the least
deviation, deterministic ties); arcs left over get no direction but still count
for shortest paths. Signs treat offsets under :data:`SIGN_TOL_FRACTION` of the
median edge length as 0; :attr:`SumoNetwork.successors` keeps the turn connections.
``docs/adapter.md`` states the rules.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax import SAXException

import numpy as np

from pgmarl_sumo.core.closures import LaneMap
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.topology import Topology
from pgmarl_sumo.core.validation import read_xml

if TYPE_CHECKING:  # sumolib, scipy and pandas load where they are used, so a parser builds without them
    import pandas as pd
    import sumolib
    from scipy.sparse import csr_matrix

#: vClass of the inspection fleet: arcs need a lane allowing it.
FLEET_VCLASS = "delivery"
#: ``sign_tol`` as a fraction of the median arc length.
SIGN_TOL_FRACTION = 0.25
#: Compass angles (radians) in action order: north, south, west, east.
COMPASS = np.array([0.5, 1.5, 1.0, 0.0]) * np.pi
_TIE_BIAS = 1e-9 * np.arange(4)
_FORBIDDEN = 1e6


@dataclass(frozen=True, eq=False)
class SumoNetwork:
    """A SUMO network as a Topology plus what the runner needs to drive it.

    Attributes:
        topology: nodes = junctions, arcs = fleet-usable edges.
        net_file: the ``.net.xml`` read.
        vclass: the fleet vClass the arcs were filtered with.
        lanes: per arc id, its lane ids that allow ``vclass``, by lane index.
        lane_arc: per such lane id, ``(arc index, position in lanes[arc id])``.
        successors: ``(m, m)`` CSR, ``successors[a, b] = 1`` where a connection
            allowed for ``vclass`` leads from arc a onto arc b.
        turn_ok: ``(m, 4)`` whether the compass move d at arc a's end node
            exists and is connected from a.
        ignored_ids: edge and lane ids of the file the fleet cannot use
            (closing them is valid and has no effect on the Topology).
        speed_limit: ``(m,)`` speed limit of each arc (m/s, its fastest fleet
            lane), or None where unknown.
    """

    topology: Topology
    net_file: Path
    vclass: str
    lanes: dict[str, tuple[str, ...]]
    lane_arc: dict[str, tuple[int, int]]
    successors: csr_matrix
    turn_ok: np.ndarray
    ignored_ids: frozenset[str]
    speed_limit: np.ndarray | None = None

    def next_arcs(self, arc: int) -> np.ndarray:
        """Arc indices connected from ``arc`` for the fleet (closures not applied)."""
        s = self.successors
        return s.indices[s.indptr[arc] : s.indptr[arc + 1]]

    def lane_map(self) -> LaneMap:
        """How the fleet-usable lanes map onto the arcs (for lane and partial closures)."""
        n_lanes = np.zeros(self.topology.n_arcs, dtype=np.int64)
        for a, lanes in self.lanes.items():
            n_lanes[self.topology.arc_index(a)] = len(lanes)
        return LaneMap(n_lanes, self.lane_arc, self.ignored_ids, self.vclass,
                       f"edge or lane of {self.net_file}")


def config_files(cfg: str | Path, option: str) -> list[Path]:
    """Files named by ``option`` (e.g. ``"net-file"``) in a ``.sumocfg``.

    The value is a comma-separated list, resolved relative to the cfg's
    folder; the ``<gui_only>`` section is ignored. Missing option: ``[]``.
    """
    cfg = Path(cfg)
    root = read_xml(cfg)
    values = [
        el.get("value", "")
        for section in root
        if section.tag != "gui_only"
        for el in section
        if el.tag == option
    ]
    names = [v.strip() for value in values for v in value.split(",") if v.strip()]
    return [p if p.is_absolute() else cfg.parent / p for p in map(Path, names)]


def net_file_of(path: str | Path) -> Path:
    """The ``.net.xml`` behind ``path``: itself, or a ``.sumocfg``/``.cfg``'s net-file."""
    path = Path(path)
    if path.suffix not in (".sumocfg", ".cfg"):
        return path
    nets = config_files(path, "net-file")
    if len(nets) != 1:
        raise InputError(f"{path}: input/net-file must name exactly one file, found {len(nets)}")
    return nets[0]


def load_network(
    path: str | Path,
    vclass: str = FLEET_VCLASS,
    sign_tol_fraction: float = SIGN_TOL_FRACTION,
) -> SumoNetwork:
    """Read a ``.net.xml`` or ``.sumocfg`` into a :class:`SumoNetwork` (a copy of the one read first in
    this process while the net file stays as it was).

    >>> from pgmarl_sumo import sumo_nets
    >>> net = load_network(sumo_nets.scenario_path("district10"))
    >>> net.topology.n_nodes, net.topology.n_arcs
    (100, 360)
    >>> a0 = net.topology.node_index("A0")
    >>> [net.topology.arc_ids[a] for a in net.topology.dir_arc[a0] if a >= 0]
    ['A0A1', 'A0B0']
    """
    import sumolib

    if not sumolib.net.lane.is_vehicle_class(vclass):
        raise InputError(f"vclass: unknown SUMO vehicle class {vclass!r}")
    net_file = net_file_of(path)
    if not net_file.is_file():
        raise InputError(f"{net_file}: net file not found")
    return copy.deepcopy(_read_network(net_file, stamp(net_file), vclass, sign_tol_fraction))


def stamp(*paths: Path) -> tuple[tuple[str, int, int], ...]:
    """What identifies the contents of ``paths`` cheaply: each resolved path, mtime and size."""
    stats = [(Path(p).resolve(), Path(p).stat()) for p in paths]
    return tuple((str(p), st.st_mtime_ns, st.st_size) for p, st in stats)


def edge_segments(net_file: Path) -> pd.DataFrame:
    """One row per straight piece of every non-internal edge's shape (for the map)."""
    return _edge_segments(Path(net_file), stamp(net_file)).copy()


@functools.lru_cache(maxsize=4)
def _edge_segments(net_file: Path, file_stamp: tuple) -> pd.DataFrame:
    import pandas as pd
    import sumolib

    rows = []
    for e in sumolib.net.readNet(str(net_file), withFoes=False).getEdges(withInternal=False):
        shape = e.getShape()
        rows += [(e.getID(), *a, *b) for a, b in zip(shape[:-1], shape[1:], strict=True)]
    return pd.DataFrame(rows, columns=["edge", "x0", "y0", "x1", "y1"])


@functools.lru_cache(maxsize=4)
def _read_network(net_file: Path, file_stamp: tuple, vclass: str, sign_tol_fraction: float) -> SumoNetwork:
    """:func:`load_network`'s reading, once per net file (as it is) and filter in a process; callers get
    copies, since an episode or a closure schedule alters the Topology's mask."""
    import sumolib
    from scipy.sparse import csr_matrix

    try:
        net = sumolib.net.readNet(str(net_file), withFoes=False)
    except (SAXException, ValueError, KeyError, AttributeError, TypeError) as exc:
        raise InputError(f"{net_file}: not a readable SUMO network ({exc})") from None

    usable, ignored = [], set()
    for e in net.getEdges(withInternal=False):
        lanes = [lane for lane in e.getLanes() if lane.allows(vclass)]
        if lanes:
            usable.append((e, lanes))
            ignored.update(lane.getID() for lane in e.getLanes() if not lane.allows(vclass))
        else:
            ignored.add(e.getID())
            ignored.update(lane.getID() for lane in e.getLanes())
    n_edges = len(net.getEdges(withInternal=False))
    if not n_edges:
        raise InputError(f"{net_file}: no edges (is it a SUMO network?)")
    if not usable:
        raise InputError(f"{net_file}: none of its {n_edges} edges allows vClass {vclass!r}; "
                         f"{vclass_advice(net, vclass)}")

    nodes = net.getNodes()
    node_pos = {n.getID(): i for i, n in enumerate(nodes)}
    src_all = np.array([node_pos[e.getFromNode().getID()] for e, _ in usable])
    dst_all = np.array([node_pos[e.getToNode().getID()] for e, _ in usable])
    kept = np.unique(np.concatenate([src_all, dst_all]))
    renum = np.full(len(nodes), -1, dtype=np.int64)
    renum[kept] = np.arange(kept.size)
    src, dst = renum[src_all], renum[dst_all]
    xy = np.array([nodes[i].getCoord()[:2] for i in kept], dtype=np.float64)
    arc_ids = tuple(e.getID() for e, _ in usable)
    length = np.array([e.getLength() for e, _ in usable], dtype=np.float64)

    dir_arc = assign_directions(xy, src, dst, arc_ids)
    topology = Topology(
        node_ids=tuple(nodes[i].getID() for i in kept),
        xy=xy,
        arc_src=src,
        arc_dst=dst,
        arc_ids=arc_ids,
        arc_length=length,
        dir_arc=dir_arc,
        sign_tol=float(sign_tol_fraction * np.median(length)),
    )
    pairs = np.array(
        [(i, topology.find_arc(t.getID())) for i, (e, _) in enumerate(usable)
         for t in e.getAllowedOutgoing(vclass)],
        dtype=np.int64,
    ).reshape(-1, 2)
    pairs = pairs[pairs[:, 1] >= 0]
    m = len(arc_ids)
    successors = csr_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                            shape=(m, m))
    successors.sum_duplicates()
    lanes = {e.getID(): tuple(lane.getID() for lane in ls) for e, ls in usable}
    lane_arc = {lane: (topology.arc_index(a), k) for a, ls in lanes.items() for k, lane in enumerate(ls)}
    return SumoNetwork(
        topology=topology,
        net_file=net_file,
        vclass=vclass,
        lanes=lanes,
        lane_arc=lane_arc,
        successors=successors,
        turn_ok=_turn_table(topology, successors),
        ignored_ids=frozenset(ignored),
        speed_limit=np.array([max(lane.getSpeed() for lane in ls) for _, ls in usable], dtype=np.float64),
    )


def vclass_census(net: sumolib.net.Net) -> dict[str, int]:
    """Per road vehicle class, the non-internal edges with a lane allowing it."""
    import sumolib

    edges = net.getEdges(withInternal=False)
    return {c: sum(any(lane.allows(c) for lane in e.getLanes()) for e in edges)
            for c in sorted(sumolib.net.lane.SUMO_ROAD_MOTOR_CLASSES)}


def vclass_advice(net: sumolib.net.Net, vclass: str) -> str:
    """A hint naming the road vClass that may use the most edges, when it beats ``vclass``."""
    census = vclass_census(net)
    best = max(census, key=lambda c: (census[c], c == "passenger"))
    if census[best] > census.get(vclass, 0):
        return f"vClass {best!r} may use {census[best]}: choose the fleet's class with --vclass {best}"
    return "no other road vClass may use more edges (see the lanes' allow/disallow in the network)"


def assign_directions(
    xy: np.ndarray, src: np.ndarray, dst: np.ndarray, arc_ids: tuple[str, ...]
) -> np.ndarray:
    """``(n, 4)`` arc per node and compass direction by the module's clash rule (-1: none)."""
    n = len(xy)
    vec = xy[dst] - xy[src]
    angle = np.arctan2(vec[:, 1], vec[:, 0])
    dev = np.abs((angle[:, None] - COMPASS[None, :] + np.pi) % (2 * np.pi) - np.pi)
    cost = np.where(dev < np.pi / 2 - 1e-9, dev + _TIE_BIAS, _FORBIDDEN)
    ok = (src != dst) & np.any(vec != 0, axis=1)
    nearest = np.argmin(cost, axis=1)
    key = src * 4 + nearest
    count = np.bincount(key[ok], minlength=4 * n)
    clash = np.zeros(n, dtype=bool)
    clash[src[ok][count[key[ok]] > 1]] = True

    dir_arc = np.full((n, 4), -1, dtype=np.int64)
    easy = ok & ~clash[src]
    dir_arc[src[easy], nearest[easy]] = np.flatnonzero(easy)
    hard = np.flatnonzero(ok & clash[src])
    if hard.size:
        from scipy.optimize import linear_sum_assignment

        order = hard[np.lexsort((np.array([arc_ids[a] for a in hard]), src[hard]))]
        bounds = np.flatnonzero(np.diff(src[order])) + 1
        for group in np.split(order, bounds):
            rows, cols = linear_sum_assignment(cost[group])
            good = cost[group[rows], cols] < _FORBIDDEN
            dir_arc[src[group[0]], cols[good]] = group[rows[good]]
    return dir_arc


def _turn_table(topology: Topology, successors: csr_matrix) -> np.ndarray:
    """``(m, 4)`` compass moves at each arc's end node that a connection allows."""
    cand = topology.dir_arc[topology.arc_dst]
    rows = np.repeat(np.arange(topology.n_arcs), 4)
    hit = np.asarray(successors[rows, np.where(cand >= 0, cand, 0).ravel()]).reshape(cand.shape)
    return (cand >= 0) & (hit > 0)
