"""Cost of a run against the size of its closure schedule, in this tree and in the tree before.

For each ``--rows`` count, a closures CSV of that many rows (seeded: district10 edges, begin
uniform in [0, 290) s, duration uniform in [1, 20) s) is given to the same command,

    pgmarl-sumo run --closures FILE --strategies hungarian-bfs --episodes 1 --horizon 300
                    --fleet 2 --tasks 2 --workers 1 --quiet --out OUT

run once in this tree and once in the tree of ``--base`` (default ``main``; its files are
taken with ``git archive`` and put first on ``PYTHONPATH``, with this tree's virtual
environment), alternating, ``--repeats`` times. A run over ``--cap`` seconds is stopped and
shown as ``>CAP``; each process may hold ``--memory-cap`` GiB of address space, and a run that
fails (out of memory) is shown as ``failed``. Figures are wall seconds of the whole command (the
best of the repeats) and the peak resident memory of its main process. Where both trees
finish, their result files (episodes, tasks, trajectories, closures) must be byte-identical,
and this tree must finish every run, or the script exits 1.

    python benchmarks/bench_closures.py [--rows 0,2000,8000,100000] [--base main] [--cap 600]
                                        [--memory-cap 4] [--repeats 1]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ("episodes.csv", "tasks.csv", "trajectories.parquet", "closures.csv")
COMMAND = ["run", "--strategies", "hungarian-bfs", "--episodes", "1", "--horizon", "300", "--fleet", "2",
           "--tasks", "2", "--workers", "1", "--quiet"]


def schedule(path: Path, rows: int, seed: int = 0) -> Path:
    """A closures CSV of ``rows`` seeded closures on district10's edges."""
    import sumolib

    from pgmarl_sumo.sumo_nets import scenario_path

    net = scenario_path().with_suffix("").with_suffix(".net.xml")
    edges = sorted(e.getID() for e in sumolib.net.readNet(str(net)).getEdges(withInternal=False))
    rng = np.random.default_rng(seed)
    begin = rng.uniform(0, 290, rows)
    end = begin + rng.uniform(1, 20, rows)
    names = np.array(edges)[rng.integers(0, len(edges), rows)]
    path.write_text("target,begin_s,end_s\n" + "".join(f"{e},{b:.2f},{s:.2f}\n"
                                                      for e, b, s in zip(names, begin, end, strict=True)))
    return path


def base_tree(rev: str, into: Path) -> Path:
    """The files of ``rev`` in ``into``, laid out as the installed package (its mapped folders inside)."""
    into.mkdir(parents=True, exist_ok=True)
    archive = into / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), rev], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    for name in ("allocation", "analysis", "sumo_nets"):
        (into / "pgmarl_sumo" / name).symlink_to(into / name, target_is_directory=True)
    return into


def timed(tree: Path | None, closures: Path, out: Path, cap: float,
          memory: float) -> tuple[float | str, float]:
    """(wall seconds, or why there are none, and the peak MiB of the main process) of one run."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (int(memory * 2**30),) * 2)

    env = dict(os.environ, PYTHONPATH=str(tree)) if tree else dict(os.environ)  # run from out's folder,
    # so that no pgmarl_sumo in the working folder comes first
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "pgmarl_sumo.cli.main", *COMMAND, "--closures",
                             str(closures), "--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True, cwd=out.parent, preexec_fn=limit)
    while True:  # wait4, not Popen.poll: its resource usage is the figure
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        wall = time.perf_counter() - start
        if pid:
            break
        if wall >= cap:
            os.killpg(proc.pid, 9)
            _, status, usage = os.wait4(proc.pid, 0)
            return f">{cap:g}", usage.ru_maxrss / 1024
        time.sleep(0.1)
    if os.waitstatus_to_exitcode(status) != 0:
        last = proc.stderr.read().decode(errors="replace").strip().splitlines()[-1:]
        print(f"  {closures.name} failed: {last[0][:160] if last else status}")
        return "failed", usage.ru_maxrss / 1024
    return wall, usage.ru_maxrss / 1024


def same_results(a: Path, b: Path) -> bool:
    """Whether two run folders hold byte-identical result files."""
    return all((a / f).read_bytes() == (b / f).read_bytes() for f in RESULTS)


def best_of(runs: list[tuple[float | str, float]]) -> tuple[float | str, float]:
    """The fastest timed run (else the last run's status) and the largest peak memory."""
    walls = [w for w, _ in runs if isinstance(w, float)]
    return (min(walls) if walls else runs[-1][0]), max(m for _, m in runs)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rows", default="0,2000,8000,100000")
    p.add_argument("--base", default="main", help="git revision of the tree before (default: main)")
    p.add_argument("--cap", type=float, default=600.0, help="seconds a run may take (default: 600)")
    p.add_argument("--memory-cap", type=float, default=4.0, help="GiB of address space a process may hold")
    p.add_argument("--repeats", type=int, default=1)
    args = p.parse_args()
    rows = [int(r) for r in args.rows.split(",")]
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench-closures-") as tmp:
        tmp = Path(tmp)
        before = base_tree(args.base, tmp / "base")
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.base],
                                capture_output=True, text=True).stdout.strip()
        print(f"base {args.base} = {commit}; cap {args.cap:g} s; wall s, best of {args.repeats}; "
              f"load {os.getloadavg()[0]:.2f}")
        print(f"{'rows':>7} {'before s':>9} {'now s':>8} {'before/now':>10} {'before MiB':>10} "
              f"{'now MiB':>8}")
        for n in rows:
            closures = schedule(tmp / f"c{n}.csv", n)
            runs: dict[str, list[tuple[float | str, float]]] = {"before": [], "now": []}
            for r in range(args.repeats):
                for name, tree in (("before", before), ("now", None)):
                    out = tmp / f"{name}-{n}-{r}"
                    runs[name].append(timed(tree, closures, out, args.cap, args.memory_cap))
            (b, bm), (w, wm) = best_of(runs["before"]), best_of(runs["now"])
            both = isinstance(b, float) and isinstance(w, float)
            same = not both or same_results(tmp / f"before-{n}-0", tmp / f"now-{n}-0")
            ok &= same and isinstance(w, float)
            ratio = "-" if not isinstance(w, float) or b == "failed" else f"{b / w:.2f}" if both else \
                f">{args.cap / w:.1f}"
            shown = [f"{v:.1f}" if isinstance(v, float) else v for v in (b, w)]
            print(f"{n:>7} {shown[0]:>9} {shown[1]:>8} {ratio:>10} {bm:>10.0f} {wm:>8.0f}"
                  + ("" if same else "  RESULTS DIFFER"), flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
