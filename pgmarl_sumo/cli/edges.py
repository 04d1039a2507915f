"""``pgmarl-sumo edges SCENARIO``: the edge ids of a scenario with their street names, to close or to
start from."""

from __future__ import annotations

import argparse
import math

from pgmarl_sumo.cli.common import scenario_path
from pgmarl_sumo.core.errors import InputError

HELP = "list a scenario's edges: ids, street names, lengths, lanes, whether the fleet may use them"


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in the network's metres, not {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y, not {text!r}")
    return x, y


def _limit(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def _edges(args: argparse.Namespace) -> None:
    import sumolib

    from pgmarl_sumo.sumo.adapter import net_file_of
    from pgmarl_sumo.sumo.streets import edge_table

    if not sumolib.net.lane.is_vehicle_class(args.vclass):
        raise InputError(f"--vclass: unknown SUMO vehicle class {args.vclass!r}")
    scenario = scenario_path(args.scenario)
    table = edge_table(net_file_of(scenario), args.vclass, args.near)
    if args.name:
        table = table[table["street"].str.contains(args.name, case=False, regex=False)
                      | table["edge"].str.contains(args.name, case=False, regex=False)]
        if table.empty:
            raise InputError(f"--name {args.name!r}: no edge of {scenario.name} has it in its id or street "
                             "name")
    if args.limit:
        table = table.head(args.limit)
    shown = table.assign(fleet=table["fleet"].map({True: "yes", False: "no"}),
                         street=table["street"].replace("", "-"), reverse=table["reverse"].replace("", "-"))
    print(shown.to_string(index=False))


def register(sub) -> None:
    """Add the ``edges`` command."""
    from pgmarl_sumo.sumo.adapter import FLEET_VCLASS

    p = sub.add_parser("edges", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.",
                       epilog="A street (both directions) is closed with run --close "
                       "street:NAME@BEGIN:END, or street:EDGE@BEGIN:END for an edge and its reverse.")
    p.add_argument("scenario", nargs="?", help="a .sumocfg, or a bundled name (default: district10)")
    find = p.add_argument_group("which edges")
    find.add_argument("--near", type=_point, metavar="X,Y",
                      help="nearest first to this point (the network's metres, as on map.png), with "
                      "distance_m")
    find.add_argument("--name", metavar="TEXT", help="only edges whose street name or id contains TEXT "
                      "(case ignored)")
    find.add_argument("--limit", type=_limit, metavar="N", help="at most N rows (default: all)")
    find.add_argument("--vclass", default=FLEET_VCLASS,
                      help=f"the fleet's vClass, for the fleet column (default: {FLEET_VCLASS})")
    p.set_defaults(func=_edges)
