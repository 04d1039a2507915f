"""A Ray backend for :func:`pgmarl_sumo.runs.executor.run_jobs` (``pip install "pgmarl-sumo[ray]"``).

Jobs run on Ray actors (``num_cpus=1``, at most ``workers`` of them), each a
:class:`pgmarl_sumo.runs.executor.JobRunner`: job after job in a worker interpreter
of its own (libsumo holds one simulation per process), a fresh one after a
failed job, as on the local backend, with its folder in the work folder's
``runners`` (removed by the driver once it has killed the actors); each result comes back to the
driver, which saves it in the work folder as it arrives, so resume, retries of
dead workers and the error of a failed job are those of the local backend.
Without ``address`` a local Ray instance with ``workers`` CPUs is started (and
stopped at the end); an already initialised Ray is used as it is. Paths in the
jobs (scenario files, the work folder's rerouter files) must be the same on
every node of a cluster, e.g. on a shared file system.
"""

from __future__ import annotations

import shutil
from collections import deque
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.jobkeys import scratch_dir
from pgmarl_sumo.runs.executor import STOP_GRACE_S, JobRunner, save_result


def require_ray():
    """The ``ray`` module, or an :class:`InputError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise InputError('--backend ray: Ray is not installed; pip install "pgmarl-sumo[ray]"') from None
    return ray


def ray_backend(address: str | None = None) -> Callable[..., None]:
    """The ``backend`` argument of :func:`~pgmarl_sumo.runs.executor.run_jobs` that runs jobs on Ray."""
    return partial(run_ray, address=address)


def run_ray(target: tuple[str, str], jobs: Sequence[object], keys: Sequence[str], pending: deque,
            out: list, results_dir: Path, *, workers: int, retries: int, bar,
            job_timeout: float | None = None, address: str | None = None) -> None:
    """Run the ``pending`` ``(index, attempt)`` jobs as Ray tasks, filling ``out`` and ``results_dir``."""
    ray = require_ray()
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address or "local", num_cpus=None if address else (workers or None),
                     include_dashboard=False, log_to_driver=False, configure_logging=False)
        except ConnectionError as exc:
            raise InputError(f"--address {address}: no Ray cluster there ({exc})") from None
    limit = workers if workers > 0 else max(1, int(ray.cluster_resources().get("CPU", 1)))
    runner = ray.remote(num_cpus=1, max_restarts=0)(JobRunner)
    folders = results_dir.parent / "runners"  # the actors' own folders, removed at the end
    folders.mkdir(exist_ok=True)
    idle: list = []
    actors: list = []
    running: dict = {}  # task -> (index, attempt, actor)
    try:
        while pending or running:
            while pending and (idle or len(actors) < limit):
                i, attempt = pending.popleft()
                if not idle:
                    actors.append(runner.remote(str(folders)))
                    idle.append(actors[-1])
                actor = idle.pop()
                running[actor.run.remote(target, jobs[i], keys[i], job_timeout)] = (i, attempt, actor)
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                i, attempt, actor = running[ref]
                try:
                    result, death = ray.get(ref)
                    idle.append(actor)
                except ray.exceptions.RayError as exc:  # the actor's own process was lost
                    result, death = None, f"Ray task failed ({type(exc).__name__})"
                    actors.remove(actor)
                # the scratch folder first: a stop landing once the task has left ``running`` leaves none
                shutil.rmtree(scratch_dir(results_dir.parent, keys[i]), ignore_errors=True)
                del running[ref]
                if result is None and attempt < retries:
                    pending.append((i, attempt + 1))
                    continue
                if result is None:  # not saved, as on the local backend: a resumed run tries again
                    result = {"error": death + (f" after {attempt + 1} attempts" if attempt else "")}
                else:
                    save_result(results_dir, keys[i], result)
                out[i] = result
                bar.update()
    finally:
        for actor in actors:  # its worker process exits once the actor is gone
            ray.kill(actor)
        if running:  # the killed actors' tasks end, then their scratch folders go
            ray.wait(list(running), num_returns=len(running), timeout=STOP_GRACE_S)
        for i, _, _ in running.values():
            shutil.rmtree(scratch_dir(results_dir.parent, keys[i]), ignore_errors=True)
        shutil.rmtree(folders, ignore_errors=True)  # the killed actors' own folders
        if started:
            ray.shutdown()
