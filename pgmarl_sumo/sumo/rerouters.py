"""Rerouters for the runtime closures, so traffic departing during a closure is routed around it.

Closing an edge's lanes at run time stops vehicles entering it, but a
vehicle departing later still has it in its route and waits there (and
teleports). SUMO's own mechanism for this is a rerouter upstream of the
closed edge: :func:`write_closure_rerouters` runs SUMO's
``tools/generateRerouters.py`` (which picks the upstream edges) once per
closure interval and keeps its rerouters as *soft* closings (no permission
change: the runner sets the permissions itself), so every vehicle that
reaches a rerouter edge while the closure holds is rerouted.
Lane closures that leave other lanes open need no rerouting and get none.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

from pgmarl_sumo.closures import Closure
from pgmarl_sumo.errors import InputError


def _tool() -> Path:
    import sumo

    return Path(sumo.SUMO_HOME) / "tools" / "generateRerouters.py"


def write_closure_rerouters(
    net_file: Path, closures: list[Closure], edge_ids: set[str], out: Path
) -> Path | None:
    """An additional file with rerouters for the edge closures among ``closures`` (None if there are none).

    ``edge_ids`` are the network's edges: other targets are lanes.
    """
    by_interval: dict[tuple[float, float], list[str]] = defaultdict(list)
    for c in closures:
        if c.target in edge_ids:
            by_interval[(c.begin_s, c.end_s)].append(c.target)
    if not by_interval:
        return None
    root = ET.Element("additional")
    with tempfile.TemporaryDirectory(prefix="pgmarl-sumo-rerouters-") as tmp:
        for i, ((begin, end), edges) in enumerate(sorted(by_interval.items())):
            part = Path(tmp) / f"part{i}.xml"
            closed = ",".join(sorted(set(edges)))
            until = f"{end:g}" if end != float("inf") else "1e15"
            cmd = [sys.executable, str(_tool()), "-n", str(net_file), f"--closed-edges={closed}",
                   "-b", f"{begin:g}", "-e", until, "-i", f"pgmarl_closure_{i}_", "-o", str(part)]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0 or not part.exists():
                msg = (done.stderr.strip().splitlines() or ["no output"])[-1]
                raise InputError(f"closures: SUMO's generateRerouters.py failed for {edges}: {msg}")
            # the tool's header comment repeats the edge ids, and an OpenStreetMap id's "--" is not
            # allowed in an XML comment: drop the comments before parsing
            text = re.sub(r"<!--.*?-->", "", part.read_text(), flags=re.S)
            for rerouter in ET.fromstring(text).iter("rerouter"):
                if not rerouter.get("edges", "").strip():
                    continue  # no edge upstream of the closure: nothing to inform
                for closing in rerouter.iter("closingReroute"):
                    closing.attrib.pop("allow", None)
                    closing.attrib.pop("disallow", None)
                root.append(rerouter)
    ET.ElementTree(root).write(out, encoding="unicode")
    return out
