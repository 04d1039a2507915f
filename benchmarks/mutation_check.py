"""Mutation check: break the learning core one way at a time and see whether the fast tests notice.

Each mutation replaces one exact snippet of a core module (the pure-Python
reference in ``core.qtable``, ``grid.rewards``, ``moves``, ``observation``, the SUMO env's shaping,
the SUMO dispatch's tie rule, and the compiled kernel's training and evaluation) in a copy of
the project; the fast suite then runs on the copy (``pytest -x -m "not slow"``, stopping at
the first failure). A mutation is *killed* when a test fails; the line names that test. The
script prints one line per mutation and the kill rate; it exits 1 if the unmutated copy
fails, or a snippet is no longer found (the list has gone stale).

    python benchmarks/mutation_check.py [--only SUBSTRING ...] [--ignore TEST_FILE ...] [--list]

Mutations of the kernel make numba recompile it in the copy (tens of seconds each).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
K = "pgmarl_sumo/grid/kernel.py"
#: (name, file, snippet, replacement)
MUTATIONS: tuple[tuple[str, str, str, str], ...] = (
    ("no Q update", "pgmarl_sumo/core/qtable.py",
     "np.add.at(q, (agents, states, actions), alpha * (rewards + gamma * boot - old))",
     "np.add.at(q, (agents, states, actions), 0.0 * old)"),
    ("eta hard-coded", "pgmarl_sumo/grid/rewards.py",
     "shaping = cfg.eta * (before - after)", "shaping = 1.5 * (before - after)"),
    ("alpha decay ignored", "pgmarl_sumo/core/qtable.py",
     "return self.alpha + (self.alpha_end - self.alpha) * frac", "return self.alpha"),
    ("greedy ties not random", "pgmarl_sumo/core/qtable.py",
     "np.argmax(best * rng.random(q.shape), axis=1)",
     "np.argmax(best + 0 * rng.random(q.shape), axis=1)"),
    ("SUMO greedy choice: ties not random", "pgmarl_sumo/core/qtable.py",
     "key=lambda i: draw[i] if row[i] == best else 0.0", "key=lambda i: 1.0 if row[i] == best else 0.0"),
    ("bootstrap through terminal", "pgmarl_sumo/grid/training.py",
     "terminal = out.reached_target[learners] | env.finished",
     "terminal = out.reached_target[learners] & False"),
    ("collision penalty dropped", "pgmarl_sumo/grid/rewards.py",
     "cfg.collision * out.collided", "0.0 * out.collided"),
    ("ng shaping without gamma", "pgmarl_sumo/grid/rewards.py",
     "shaping = cfg.eta * (before - cfg.gamma * after)", "shaping = cfg.eta * (before - after)"),
    ("SUMO shaping: eta hard-coded", "pgmarl_sumo/sumo/env.py",
     "+= w.eta * (d - gamma * d_next)", "+= 1.5 * (d - gamma * d_next)"),
    ("SUMO shaping: ng without gamma", "pgmarl_sumo/sumo/env.py",
     'gamma = 1.0 if self.cfg.sumo_shaping == "paper" else w.gamma', "gamma = 1.0"),
    ("SUMO env: congestion ignores halting vehicles", "pgmarl_sumo/sumo/env.py",
     "out[i] = halting > 0 or speed < fraction", "out[i] = speed < fraction"),
    ("SUMO env: congestion fraction ignored", "pgmarl_sumo/sumo/env.py",
     "speed < fraction * self.limits", "speed < 0.5 * self.limits"),
    ("swap conflicts allowed", "pgmarl_sumo/grid/moves.py", "block = vertex | swap", "block = vertex"),
    ("teammates not sensed", "pgmarl_sumo/core/observation.py",
     "bits = bits | (mate * (1 << np.arange(4))).sum(axis=1)", "bits = bits"),
    ("sign axes swapped", "pgmarl_sumo/core/observation.py",
     "((signs[:, 0] + 1) * 3 + (signs[:, 1] + 1)) * 16", "((signs[:, 1] + 1) * 3 + (signs[:, 0] + 1)) * 16"),
    ("kernel: no Q update", K,
     "q[tables[i], states[i], acts[i]] += inc[i]", "q[tables[i], states[i], acts[i]] += 0.0 * inc[i]"),
    ("kernel: eta hard-coded", K, "shape = eta * (b - after)", "shape = 1.5 * (b - after)"),
    ("kernel: alpha decay ignored", K, "eps[e], alpha[e], gamma", "eps[e], alpha[0], gamma"),
    ("kernel: bootstrap through terminal", K,
     "boot = 0.0 if reached[i] or done == n_tasks else", "boot = 0.0 if False else"),
    ("kernel: assignment tie rule dropped", K,
     "if spc[j] < lowest or (spc[j] == lowest and row4col[j] == -1):", "if spc[j] < lowest:"),
    ("kernel: swap conflicts allowed", K,
     "if pos[j] == nxt[i] and nxt[j] == pos[i]:", "if False:"),
    ("kernel: teammates not sensed", K, "b |= 1 << d", "b |= 0"),
    ("kernel: sampler shuffle skipped", K,
     "idx[i], idx[j] = idx[j], idx[i]", "idx[i], idx[j] = idx[i], idx[j]"),
    ("kernel: ng shaping without gamma", K,
     "shape = eta * (b - r_gamma * after)", "shape = eta * (b - after)"),
    ("eval kernel: descent ties not random", K,
     "val = draws[i, a] if d_next[a] == low else 0.0", "val = 1.0 if d_next[a] == low else 0.0"),
    ("eval kernel: greedy sensor ignored", K,
     "use_second = moves[p, first] < 0 and second_useful", "use_second = False and second_useful"),
    ("kernel: Q ties not random", K, "val = 1.0 if first_ties else draws[i, a]", "val = 1.0"),
    ("eval kernel: greedy targets kept", K,
     "reassign = kind == _GREEDY or every_step", "reassign = every_step"),
    ("eval kernel: no-stay ignored", K, "if not (no_stay and a == STAY):", "if True:"),
    ("eval kernel: every-step ignored", K,
     "reassign = kind == _GREEDY or every_step", "reassign = kind == _GREEDY"),
    ("SUMO dispatch: ties not kept", "pgmarl_sumo/sumo/controllers.py",
     'if self.ties == "held" else 0.0', 'if False else 0.0'),
)
PYTEST = ["-m", "pytest", "-q", "-x", "-m", "not slow", "-p", "no:cacheprovider", "tests"]


def copy_project(dst: Path) -> None:
    """The working tree without venv, git and outputs; caches kept (numba reuses them)."""
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".venv", ".git", "*.egg-info", "runs", "out", ".pytest_cache", ".ruff_cache"))


def run_tests(tree: Path, ignore: list[str]) -> tuple[bool, str, float]:
    """(passed, first failing test or '', seconds) of the fast suite in ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    start = time.perf_counter()
    out = subprocess.run([sys.executable, *PYTEST, *(f"--ignore={i}" for i in ignore)], cwd=tree,
                         env=env, capture_output=True, text=True)
    failed = re.search(r"^(?:FAILED|ERROR) (\S+)", out.stdout, re.M)
    return out.returncode == 0, failed.group(1) if failed else "", time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", action="append", default=[], metavar="SUBSTRING",
                   help="run the mutations whose name contains this (repeatable; default all)")
    p.add_argument("--list", action="store_true", help="list the mutations and exit")
    p.add_argument("--ignore", action="append", default=[], metavar="PATH",
                   help="leave this test file out (repeatable), e.g. to see what the other tests catch")
    args = p.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or any(o in m[0] for o in args.only)]
    if args.list or not chosen:
        for name, path, _, _ in MUTATIONS:
            print(f"{name:<38} {path}")
        return 0 if args.list else 2
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "project"
        copy_project(tree)
        where = subprocess.run([sys.executable, "-c", "import pgmarl_sumo; print(pgmarl_sumo.__file__)"],
                               cwd=tree, env=dict(os.environ, PYTHONPATH=str(tree)),
                               capture_output=True, text=True).stdout.strip()
        if not where.startswith(str(tree)):
            print(f"error: the copy imports pgmarl_sumo from {where}", file=sys.stderr)
            return 1
        ok, failed, sec = run_tests(tree, args.ignore)
        print(f"{'unmutated':<38} {'passes' if ok else 'FAILS'} ({sec:.0f} s) {failed}")
        if not ok:
            return 1
        caches = tree / "pgmarl_sumo" / "__pycache__"
        snapshot = Path(tmp) / "pycache"
        shutil.copytree(caches, snapshot)  # filled by the unmutated run
        killed = 0
        for name, path, old, new in chosen:
            target = tree / path
            source = target.read_text()
            if source.count(old) != 1:
                print(f"error: {name}: snippet found {source.count(old)} times in {path}",
                      file=sys.stderr)
                return 1
            stat = target.stat()
            target.write_text(source.replace(old, new))
            try:
                ok, failed, sec = run_tests(tree, args.ignore)
            finally:  # the original text, stamp and compiled caches
                target.write_text(source)
                os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))
                shutil.rmtree(caches)
                shutil.copytree(snapshot, caches)
            killed += not ok
            print(f"{name:<38} {'survived' if ok else 'killed':<8} ({sec:3.0f} s) {failed}",
                  flush=True)
    print(f"kill rate: {killed}/{len(chosen)} ({killed / len(chosen):.0%})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
