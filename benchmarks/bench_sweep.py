"""Scaling of ``pgmarl-sumo sweep`` from 1 to 2 workers, local processes and Ray, on the same jobs.

The jobs are those of ``examples/sweep-small.toml`` with ``--seeds`` seeds (2 scenarios × 2
strategies × seeds, one episode each, horizon 300 s). The cells are prepared once (pre-flight,
closures, episode plans); each measurement plans the jobs into a fresh work folder and times
:func:`pgmarl_sumo.runs.executor.run_jobs` alone, wall seconds. Ray runs on one local instance
started beforehand with 2 CPUs and warmed up (cluster start-up is printed apart, not timed in
the runs); its concurrency is capped at the number of workers. Speed-up = t(1 worker) / t(2
workers); efficiency = speed-up / 2. Order: local 1, local 2, ray 1, ray 2, ``--repeats`` times;
the best of each is used. The load average before and after is printed.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pgmarl_sumo.runs.executor import open_work, run_jobs
from pgmarl_sumo.runs.ray_executor import ray_backend
from pgmarl_sumo.runs.sumo_run import plan_jobs
from pgmarl_sumo.runs.sweep import cell_folder, load_sweep
from pgmarl_sumo.sumo.config import prepare
from pgmarl_sumo.sumo.worker import run_job

EXAMPLE = Path(__file__).parents[1] / "examples" / "sweep-small.toml"


def _time(prepared, cells, root: Path, backend: str, workers: int) -> float:
    work = open_work(Path(tempfile.mkdtemp(dir=root)), resume=False)
    plans = [plan_jobs(p, work, work / "cells" / cell_folder(c))
             for c, p in zip(cells, prepared, strict=True)]
    jobs = [j for p in plans for j in p.jobs]
    keys = [k for p in plans for k in p.keys]
    start = time.perf_counter()
    results = run_jobs(run_job, jobs, keys, work, workers=workers,
                       backend=ray_backend() if backend == "ray" else None)
    wall = time.perf_counter() - start
    failed = [r["error"] for r in results if r.get("error")]
    if failed:
        raise SystemExit(f"{backend} x{workers}: {len(failed)} job(s) failed: {failed[0]}")
    return wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3, help="seeds per scenario (default 3: 12 jobs)")
    p.add_argument("--repeats", type=int, default=1)
    args = p.parse_args()
    import ray

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        text = EXAMPLE.read_text().replace("seeds = 2 ", f"seeds = {args.seeds} ")
        (root / "sweep.toml").write_text(text)
        cells = load_sweep(root / "sweep.toml", root / "unused").cells
        prepared = [prepare(c.cfg) for c in cells]
        n_jobs = sum(len(c.cfg.strategies) * c.cfg.episodes for c in cells)
        print(f"{n_jobs} jobs, {len(cells)} cells; load average before: {os.getloadavg()[0]:.2f}")
        start = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
        ray.get([ray.remote(lambda: 0).remote() for _ in range(2)])
        print(f"ray start-up and warm-up: {time.perf_counter() - start:.1f} s (not in the runs)")
        best: dict[tuple[str, int], float] = {}
        try:
            for _ in range(args.repeats):
                for backend in ("local", "ray"):
                    for workers in (1, 2):
                        wall = _time(prepared, cells, root, backend, workers)
                        best[backend, workers] = min(wall, best.get((backend, workers), float("inf")))
                        print(f"  {backend:5s} x{workers}: {wall:6.1f} s")
        finally:
            ray.shutdown()
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print("backend   1 worker s   2 workers s   speed-up   efficiency")
    for backend in ("local", "ray"):
        one, two = best[backend, 1], best[backend, 2]
        print(f"{backend:8s} {one:11.1f} {two:13.1f} {one / two:10.2f} {one / two / 2:12.2f}")
    print(f"ray / local at 2 workers: {best['ray', 2] / best['local', 2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
