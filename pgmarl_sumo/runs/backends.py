"""Where the jobs of ``paper`` and ``ablate`` run: this process, worker processes, or Ray.

:func:`run_all` runs jobs whose every result is needed: in this process for
one local worker, else through :func:`pgmarl_sumo.runs.executor.run_jobs` (worker
processes, or Ray tasks via :mod:`pgmarl_sumo.runs.ray_executor`) in a temporary
work folder; a failed job is recorded with its error and the failures are
raised together.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from tqdm.auto import tqdm

from pgmarl_sumo.core.jobkeys import JobFailed
from pgmarl_sumo.runs.executor import open_work, remove_work, run_jobs


def run_all(fn: Callable[[object], dict], jobs: Sequence[object], keys: Sequence[str], *, workers: int = 1,
            backend: str = "local", address: str | None = None, progress: bool = False,
            desc: str = "jobs") -> list[dict]:
    """Every job's result, in order: in this process for one local worker, else through :func:`run_jobs`
    in a temporary work folder (``backend`` "local" or "ray"). A job that raises or whose worker dies is
    recorded with its error; then :class:`JobFailed` names each failed job and its error."""
    if backend == "local" and workers <= 1:
        out = []
        for job in tqdm(jobs, desc=desc, disable=not progress, leave=False):
            try:
                out.append(fn(job))
            except Exception as exc:  # as a worker reports it
                out.append({"error": f"{type(exc).__name__}: {exc}"})
    else:
        runner = None
        if backend == "ray":
            from pgmarl_sumo.runs.ray_executor import ray_backend

            runner = ray_backend(address)
        work = open_work(Path(tempfile.mkdtemp(prefix="pgmarl-sumo-jobs-")), resume=False)
        try:
            out = run_jobs(fn, jobs, keys, work, workers=workers, progress=progress, desc=desc,
                           backend=runner)
        finally:
            remove_work(work)
    failed = [f"{k}: {r['error']}" for k, r in zip(keys, out, strict=True) if "error" in r]
    if failed:
        raise JobFailed("; ".join(failed))
    return out
