"""``--help`` latency of every command: this tree against a baseline tree (the code before a change).

Each run is a fresh interpreter calling ``pgmarl_sumo.cli.main.main([COMMAND, "--help"])`` with a
tree's package first on ``sys.path``: a folder of links maps the tree's ``pgmarl_sumo`` and its
top-level ``analysis``, ``allocation`` and ``sumo_nets`` as the install does, so the installed
packages (numpy, SUMO's) are the same for both. Times are wall seconds from start to exit and the
CPU seconds of the child, best of ``--repeats``, the two trees interleaved; the ratio is this
tree's over the baseline's. A baseline folder is made with ``git archive main | tar -x -C DIR``.
The script exits 1 if a help text lacks its command's usage line.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
COMMANDS = ("run", "train", "paper", "ablate", "sweep", "replay", "edges", "scenario")


def link_farm(tree: Path, into: Path) -> Path:
    """A folder holding ``pgmarl_sumo`` of ``tree`` with its mapped packages inside, as installed."""
    package = into / "pgmarl_sumo"
    package.mkdir(parents=True)
    for entry in (tree / "pgmarl_sumo").iterdir():
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for name in ("allocation", "analysis", "sumo_nets"):
        if (tree / name).is_dir():
            (package / name).symlink_to(tree / name)
    return into


def once(path: Path, command: str) -> tuple[float, float, str]:
    """(wall s, child CPU s, help text) of one ``COMMAND --help`` run in ``path``, first on sys.path."""
    code = f"from pgmarl_sumo.cli.main import main; raise SystemExit(main([{command!r}, '--help']))"
    env = {**os.environ, "PYTHONPATH": str(path), "COLUMNS": "100"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False,
                          cwd=path)  # not the repository, whose own pgmarl_sumo would come first
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the tree to compare with")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--commands", default=",".join(COMMANDS),
                        help=f"comma-separated (default: {','.join(COMMANDS)}; a baseline lacking one: n/a)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this tree": link_farm(HERE, Path(tmp) / "new"),
                 "baseline": link_farm(args.baseline.resolve(), Path(tmp) / "old")}
        print(f"{'command':<10} {'this tree wall s':>17} {'baseline wall s':>16} {'ratio':>6} "
              f"{'this tree CPU s':>16} {'baseline CPU s':>15} {'ratio':>6}")
        bad = 0
        for command in args.commands.split(","):
            best = {name: (float("inf"), float("inf")) for name in trees}
            usage = {}
            for _ in range(args.repeats):
                for name, path in trees.items():
                    wall, cpu, text = once(path, command)
                    best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
                    usage[name] = f"usage: pgmarl-sumo {command}" in text
            if not usage["this tree"]:
                bad += 1
            (nw, nc), (bw, bc) = best["this tree"], best["baseline"]
            if not usage["baseline"]:
                print(f"{command:<10} {nw:>17.3f} {'n/a':>16} {'':>6} {nc:>16.3f} {'n/a':>15}")
                continue
            print(f"{command:<10} {nw:>17.3f} {bw:>16.3f} {nw / bw:>6.2f} {nc:>16.3f} {bc:>15.3f} "
                  f"{nc / bc:>6.2f}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
