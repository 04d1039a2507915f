"""A corpus of small SUMO scenarios built with SUMO's own tools, for tests.

Each scenario is generated into a folder on demand (``netgenerate``,
``netconvert`` and ``tools/randomTrips.py`` of the installed eclipse-sumo
wheel) with a little random background traffic and one runtime closure of a
central fleet-usable edge. :class:`Corpus` builds each one once and caches it;
``tests/conftest.py`` exposes a session-scoped instance as ``scenario_corpus``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sumo

from pgmarl_sumo.core.closures import Closure
from pgmarl_sumo.sumo.adapter import load_network

SUMO_HOME = Path(sumo.SUMO_HOME)
#: Background traffic: trips departing during the first TRAFFIC_S seconds, one per PERIOD_S.
TRAFFIC_S, PERIOD_S = 400, 8.0
#: The runtime closure ends this many seconds after the scenario's begin.
CLOSE_UNTIL_S = 330.0

GRID = ("--grid", "--grid.number", "4", "--grid.length", "120")


@dataclass(frozen=True)
class Spec:
    """How to build one scenario."""

    net: tuple[str, ...]
    """netgenerate arguments, or ``("osm",)`` for the hand-written OpenStreetMap extract."""
    begin_s: float = 0.0
    options: dict[str, str] = field(default_factory=dict)
    """Extra ``<processing>``/``<time>`` options of the cfg (option name → value)."""
    gui_only: bool = False
    """Give the cfg a ``<gui_only>`` section (settings file, delay, start)."""
    close_at_s: float = 30.0
    """Start of the runtime closure, seconds after the scenario's begin."""


SPECS: dict[str, Spec] = {
    "spider": Spec(("--spider", "--spider.arm-number", "5", "--spider.circle-number", "3",
                    "--spider.space-radius", "100")),
    "random-oneway": Spec(("--rand", "--rand.iterations", "60", "--bidi-probability", "0.5",
                           "--seed", "7")),
    "grid-lefthand": Spec((*GRID, "--lefthand")),
    "osm": Spec(("osm",)),
    "begin-25200": Spec(GRID, begin_s=25200.0),
    "step-0.5": Spec(GRID, options={"step-length": "0.5"}),
    "no-teleport": Spec(GRID, options={"time-to-teleport": "-1"}),
    "gui-only": Spec(GRID, gui_only=True),
    "fractional-closure": Spec(GRID, close_at_s=30.5),
}

#: 3 × 3 OpenStreetMap nodes with negative (not yet uploaded) ids; ways split at junctions
#: become edges ``-219816216#0``, ``-219816216#1`` and, against the way, ``--219816216#0``.
OSM_ROWS = (-219816216, -219816217, -219816218)
OSM_COLS = (-4711, -4712, -4713)


def osm_xml() -> str:
    """A hand-written OSM extract: a 3 × 3 block of residential streets, one of them one-way."""
    nodes = [f'  <node id="-{10 + 3 * r + c}" lat="{52.5200 + 0.0012 * r:.4f}" '
             f'lon="{13.4000 + 0.0018 * c:.4f}" version="1"/>' for r in range(3) for c in range(3)]
    ways = []
    for r, wid in enumerate(OSM_ROWS):
        refs = "".join(f'<nd ref="-{10 + 3 * r + c}"/>' for c in range(3))
        ways.append(f'  <way id="{wid}" version="1">{refs}<tag k="highway" v="residential"/></way>')
    for c, wid in enumerate(OSM_COLS):
        refs = "".join(f'<nd ref="-{10 + 3 * r + c}"/>' for r in range(3))
        oneway = '<tag k="oneway" v="yes"/>' if c == 1 else ""
        ways.append(f'  <way id="{wid}" version="1">{refs}<tag k="highway" v="residential"/>'
                    f"{oneway}</way>")
    return "\n".join(['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="hand">',
                      *nodes, *ways, "</osm>", ""])


def _tool(args: list[str]) -> None:
    env = {**os.environ, "SUMO_HOME": str(SUMO_HOME)}
    done = subprocess.run(args, capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed:\n{done.stdout}\n{done.stderr}")


def build_net(spec: Spec, net: Path) -> None:
    """Write ``net`` with netgenerate or, for the OSM extract, netconvert."""
    if spec.net == ("osm",):
        osm = net.with_name("extract.osm")
        osm.write_text(osm_xml())
        _tool([str(SUMO_HOME / "bin" / "netconvert"), "--osm-files", str(osm), "-o", str(net)])
    else:
        _tool([str(SUMO_HOME / "bin" / "netgenerate"), *spec.net, "-o", str(net)])


def plain_net(net: Path, nodes: dict[str, tuple[float, float]],
              edges: list[tuple[str, str, str, str]], names: dict[str, str] | None = None) -> Path:
    """A network from plain nodes ``{id: (x, y)}`` and edges ``(id, from, to, allow)`` (netconvert),
    edges named by ``names`` (edge id → street name)."""
    nod, edg = net.with_suffix(".nod.xml"), net.with_suffix(".edg.xml")
    nod.write_text("<nodes>" + "".join(f'<node id="{n}" x="{x}" y="{y}"/>' for n, (x, y) in nodes.items())
                   + "</nodes>")
    named = names or {}
    edg.write_text("<edges>" + "".join(
        f'<edge id="{e}" from="{a}" to="{b}" numLanes="1"' + (f' allow="{allow}"' if allow else "")
        + (f' name="{named[e]}"' if e in named else "") + "/>"
        for e, a, b, allow in edges) + "</edges>")
    _tool([str(SUMO_HOME / "bin" / "netconvert"), "-n", str(nod), "-e", str(edg), "-o", str(net)])
    return net


def build_routes(net: Path, routes: Path, begin_s: float) -> None:
    """Random background trips routed by duarouter (seeded)."""
    _tool([sys.executable, str(SUMO_HOME / "tools" / "randomTrips.py"), "-n", str(net),
           "-o", str(routes.with_suffix(".trips.xml")), "-r", str(routes), "-b", f"{begin_s:g}",
           "-e", f"{begin_s + TRAFFIC_S:g}", "-p", f"{PERIOD_S:g}", "--seed", "1", "--validate"])


def write_cfg(cfg: Path, spec: Spec, net: Path, routes: Path) -> None:
    """The scenario's ``.sumocfg``."""
    options = {"begin": f"{spec.begin_s:g}", **spec.options}
    time_opts = {k: v for k, v in options.items() if k in ("begin", "end", "step-length")}
    processing = {k: v for k, v in options.items() if k not in time_opts}
    lines = ["<configuration>", "    <input>", f'        <net-file value="{net.name}"/>',
             f'        <route-files value="{routes.name}"/>', "    </input>",
             "    <time>", *(f'        <{k} value="{v}"/>' for k, v in time_opts.items()), "    </time>"]
    if processing:
        lines += ["    <processing>", *(f'        <{k} value="{v}"/>' for k, v in processing.items()),
                  "    </processing>"]
    if spec.gui_only:
        (cfg.parent / "view.xml").write_text('<viewsettings><delay value="20"/></viewsettings>\n')
        lines += ["    <gui_only>", '        <gui-settings-file value="view.xml"/>',
                  '        <delay value="50"/>', '        <start value="true"/>', "    </gui_only>"]
    cfg.write_text("\n".join([*lines, "</configuration>", ""]))


def central_edge(cfg: Path) -> str:
    """A fleet-usable edge of the largest connected part, nearest the network's centre.

    OpenStreetMap-style ids (starting with ``-``) are preferred, so closures exercise them.
    """
    topo = load_network(cfg).topology
    keep = np.isin(topo.arc_src, topo.largest_component()) & np.isin(topo.arc_dst, topo.largest_component())
    keep &= topo.arc_length > 20
    mid = (topo.xy[topo.arc_src] + topo.xy[topo.arc_dst]) / 2
    dist = np.linalg.norm(mid - topo.xy.mean(axis=0), axis=1)
    osm_style = np.array([a.startswith("-") for a in topo.arc_ids])
    order = np.lexsort((dist, ~osm_style, ~keep))
    return topo.arc_ids[order[0]]


@dataclass(frozen=True)
class Built:
    """A generated scenario: its cfg, its begin time and the runtime closure to inject."""

    name: str
    cfg: Path
    begin_s: float
    closure: Closure


def build(name: str, folder: Path) -> Built:
    """Generate scenario ``name`` of :data:`SPECS` into ``folder``."""
    spec = SPECS[name]
    folder.mkdir(parents=True, exist_ok=True)
    net, routes, cfg = folder / f"{name}.net.xml", folder / f"{name}.rou.xml", folder / f"{name}.sumocfg"
    build_net(spec, net)
    build_routes(net, routes, spec.begin_s)
    write_cfg(cfg, spec, net, routes)
    closure = Closure(central_edge(cfg), spec.begin_s + spec.close_at_s, spec.begin_s + CLOSE_UNTIL_S,
                      "corpus")
    return Built(name, cfg, spec.begin_s, closure)


class Corpus:
    """Scenarios of :data:`SPECS`, each built once into ``root`` when first asked for."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._built: dict[str, Built] = {}

    def get(self, name: str) -> Built:
        if name not in self._built:
            self._built[name] = build(name, self.root / name)
        return self._built[name]
