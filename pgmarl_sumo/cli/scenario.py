"""``pgmarl-sumo scenario new OUT``: a test scenario made with SUMO's own netgenerate and randomTrips.py
from the installed eclipse-sumo wheel (:func:`pgmarl_sumo.sumo_nets.generate.new_scenario`)."""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from pathlib import Path

from pgmarl_sumo.core.errors import InputError

HELP = "make a test scenario (a grid, spider or random net with background traffic) for run"
#: (lowest, highest) of each size option
LIMITS = {"--grid": (2, 100), "arms": (3, 64), "circles": (1, 50), "--random": (2, 10_000),
          "--vehicles": (1, 100_000), "--seed": (0, 2**31 - 1)}


def _bounded(value: int, name: str) -> int:
    low, high = LIMITS[name]
    if not low <= value <= high:
        raise InputError(f"{'--spider ' + name if name in ('arms', 'circles') else name}: must be in "
                         f"{low}–{high}, got {value}")
    return value


def net_arguments(args: argparse.Namespace) -> list[str]:
    """The netgenerate arguments of ``--grid``, ``--spider`` or ``--random`` (default: a 5×5 grid)."""
    if args.spider:
        arms, _, circles = args.spider.lower().partition("x")
        try:
            arms_n, circles_n = int(arms), int(circles or 3)
        except ValueError:
            raise InputError(f"--spider: expected ARMS or ARMSxCIRCLES, e.g. 6x4, not {args.spider!r}"
                             ) from None
        return ["--spider", "--spider.arm-number", str(_bounded(arms_n, "arms")), "--spider.circle-number",
                str(_bounded(circles_n, "circles")), "--spider.space-radius", "100", "-L", "2"]
    if args.random:
        return ["--rand", "--rand.iterations", str(_bounded(args.random, "--random")), "-L", "2"]
    side = _bounded(args.grid or 5, "--grid")
    return ["--grid", "--grid.number", str(side), "--grid.length", "100", "-L", "2"]


def _new(args: argparse.Namespace) -> None:
    from pgmarl_sumo.runs.outputs import check_output
    from pgmarl_sumo.sumo.adapter import load_network
    from pgmarl_sumo.sumo_nets.generate import new_scenario

    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        raise InputError(f"OUT {args.out}: exists and is not an empty folder; name a new one")
    out = check_output(args.out, option="OUT")
    net = net_arguments(args)
    _bounded(args.seed, "--seed")
    _bounded(args.vehicles, "--vehicles")
    stem = out.name
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{stem}.", dir=out.parent))
    try:
        cfg = new_scenario(tmp, net, stem, seed=args.seed, vehicles=args.vehicles)
        topo = load_network(cfg).topology
        os.replace(tmp, out)
    except RuntimeError as exc:  # a SUMO tool's own error
        raise InputError(f"{out}: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    cfg = out / cfg.name
    print(f"wrote {cfg} ({topo.n_nodes} junctions, {topo.n_arcs} fleet edges, about {args.vehicles} "
          f"background vehicles in an hour)\nrun it: pgmarl-sumo run {cfg}")


def register(sub) -> None:
    """Add the ``scenario`` command and its ``new``."""
    p = sub.add_parser("scenario", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    new = actions.add_parser("new", help="write a new scenario folder OUT: OUT/NAME.net.xml, .rou.xml and "
                             ".sumocfg, NAME being OUT's name",
                             description="Write a new scenario folder with SUMO's netgenerate and "
                             "randomTrips.py; OUT must not exist or be empty.")
    new.add_argument("out", type=Path, metavar="OUT", help="the new scenario's folder")
    kind = new.add_argument_group("network (one of)").add_mutually_exclusive_group()
    kind.add_argument("--grid", type=int, metavar="N",
                      help="an N×N grid of 100 m blocks, two lanes (default: 5)")
    kind.add_argument("--spider", metavar="ARMS[xCIRCLES]",
                      help="a spider web of ARMS arms and CIRCLES circles (default 3), 100 m apart")
    kind.add_argument("--random", type=int, metavar="N", help="a random network of about N junctions")
    traffic = new.add_argument_group("traffic")
    traffic.add_argument("--vehicles", type=int, default=600,
                         help="background vehicles departing over an hour (default: 600)")
    traffic.add_argument("--seed", type=int, default=0, help="seed of the network and the trips (default: 0)")
    new.set_defaults(func=_new)
