"""Where the jobs of ``paper`` and ``ablate`` run: ``--workers``, ``--backend local|ray``, ``--address``.

:func:`run_all` runs jobs whose every result is needed: in this process for
one local worker, else through :func:`pgmarl_sumo.executor.run_jobs` (worker
processes, or Ray tasks via :mod:`pgmarl_sumo.ray_executor`) in a temporary
work folder; a failed job is recorded with its error and the failures are
raised together.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from tqdm.auto import tqdm

from pgmarl_sumo.errors import InputError
from pgmarl_sumo.executor import JobFailed, open_work, remove_work, run_jobs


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
            from pgmarl_sumo.ray_executor import ray_backend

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


def add_backend_options(p: argparse.ArgumentParser, jobs: str) -> None:
    """``--workers N``, ``--backend local|ray`` and ``--address A`` of a command that runs ``jobs``."""
    p.add_argument("--workers", type=int, default=1,
                   help=f"{jobs} run in N parallel worker processes (default: 1, in this process)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local worker processes (default) or Ray tasks (pip install \"pgmarl-sumo[ray]\")")
    p.add_argument("--address", help="a running Ray cluster's address (ray start --head prints it)")


def backend_options(args: argparse.Namespace, least: int = 1) -> dict:
    """The checked ``workers`` (at least ``least``), ``backend`` and ``address`` of
    :func:`add_backend_options`."""
    if args.workers < least:
        raise InputError(f"--workers: must be at least {least}, got {args.workers}")
    if args.address and args.backend != "ray":
        raise InputError("--address: only with --backend ray")
    if args.backend == "ray":
        from pgmarl_sumo.ray_executor import require_ray

        require_ray()
    return {"workers": args.workers, "backend": args.backend, "address": args.address}
