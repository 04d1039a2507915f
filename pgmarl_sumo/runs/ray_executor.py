"""A Ray backend for :func:`pgmarl_sumo.runs.executor.run_jobs` (``pip install "pgmarl-sumo[ray]"``).

Jobs run on Ray actors (``num_cpus=1``, at most ``workers`` of them), each a
:class:`RemoteRunner`: job after job in a worker interpreter of its own (libsumo holds
one simulation per process), a fresh one after a failed job, as on the local backend,
in a folder of the actor's own machine. No file system is shared: a job that reads
files (``input_files``, e.g. :class:`~pgmarl_sumo.sumo.job.Job`) travels by content,
:func:`pack` putting each distinct file into Ray's object store once and naming it by
its sha256 in the job, and the runner writes the files it lacks into its folder. Each
result comes back to the driver, which saves it in the work folder as it arrives, so
resume, retries of dead workers, the job timeout and the error of a failed job are
those of the local backend. Without ``address`` a local Ray instance with ``workers``
CPUs is started (and stopped at the end); an already initialised Ray is used as it is.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections import deque
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import write_bytes_atomic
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


def pack(job: object, key: str, contents: dict[str, bytes],
         digests: dict[str, str] | None = None) -> tuple[object, dict[str, str]]:
    """``job`` as it travels, and its layout ``{name: sha256}``: each file it reads is named
    ``inputs/GROUP/PATH`` (GROUP a digest of the group's files, PATH the file's place below the
    group's common folder), its bytes added to ``contents`` by sha256; its output folder is
    ``scratch/KEY``. Names are relative to the runner's folder, so no path of this machine travels.
    ``digests`` caches the sha256 of each file read. A job that reads no files travels as it is."""
    if not hasattr(job, "input_files"):
        return job, {}
    digests = {} if digests is None else digests
    paths, layout = {}, {}
    for group in job.input_files():
        real = [os.path.realpath(f) for f in group]
        for r in real:
            if r not in digests:
                data = Path(r).read_bytes()
                digests[r] = hashlib.sha256(data).hexdigest()
                contents.setdefault(digests[r], data)
        root = os.path.commonpath([os.path.dirname(r) for r in real])
        places = [os.path.relpath(r, root) for r in real]
        gid = hashlib.sha256(repr(sorted(zip(places, (digests[r] for r in real), strict=True))).encode())
        for name, r, place in zip(group, real, places, strict=True):
            paths[name] = f"inputs/{gid.hexdigest()[:16]}/{place}"
            layout[paths[name]] = digests[r]
    return job.relocated(paths, out_dir=f"scratch/{key}"), layout


class RemoteRunner(JobRunner):
    """A :class:`~pgmarl_sumo.runs.executor.JobRunner` that receives its jobs packed (:func:`pack`):
    it writes each input file it does not hold yet into its folder, from the object store, and runs
    the job with its paths there."""

    def run_packed(self, target: tuple[str, str], job: object, key: str, job_timeout: float | None,
                   layout: dict[str, str], refs: dict) -> tuple[dict | None, str]:
        """:meth:`run` of a packed job; ``refs`` holds the object of each sha256 of ``layout``."""
        import ray

        missing = [name for name in layout if not (self.work / name).is_file()]
        for name, data in zip(missing, ray.get([refs[layout[n]] for n in missing]), strict=True):
            write_bytes_atomic(self.work / name, data)
        scratch = self.work / "scratch" / key
        if layout:
            job = job.relocated({name: str(self.work / name) for name in layout}, out_dir=str(scratch))
        try:
            return self.run(target, job, key, job_timeout)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)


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
    runner = ray.remote(num_cpus=1, max_restarts=0)(RemoteRunner)
    digests: dict[str, str] = {}
    refs: dict[str, object] = {}  # sha256 -> its object in the store, put once
    packed: dict[int, tuple[object, dict[str, str]]] = {}
    idle: list = []
    actors: list = []
    running: dict = {}  # task -> (index, attempt, actor)
    try:
        while pending or running:
            while pending and (idle or len(actors) < limit):
                i, attempt = pending.popleft()
                if i not in packed:
                    contents: dict[str, bytes] = {}
                    packed[i] = pack(jobs[i], keys[i], contents, digests)
                    refs.update({sha: ray.put(data) for sha, data in contents.items() if sha not in refs})
                if not idle:
                    actors.append(runner.remote())
                    idle.append(actors[-1])
                actor = idle.pop()
                job, layout = packed[i]
                task = actor.run_packed.remote(target, job, keys[i], job_timeout, layout,
                                               {sha: refs[sha] for sha in layout.values()})
                running[task] = (i, attempt, actor)
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                i, attempt, actor = running[ref]
                try:
                    result, death = ray.get(ref)
                    idle.append(actor)
                except ray.exceptions.RayError as exc:  # the actor's own process was lost
                    result, death = None, f"Ray task failed ({type(exc).__name__})"
                    actors.remove(actor)
                # a job that writes the driver's scratch folder (one machine): it goes first, so that a
                # stop landing once the task has left ``running`` leaves none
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
        closing = [a.close.remote() for a in idle]  # an idle runner removes its folder itself
        if closing:
            ray.wait(closing, num_returns=len(closing), timeout=STOP_GRACE_S)
        for actor in actors:  # its worker process exits once the actor is gone; a busy runner's folder
            ray.kill(actor)   # goes with the next runner started on its machine
        if running:  # the killed actors' tasks end, then their scratch folders go
            ray.wait(list(running), num_returns=len(running), timeout=STOP_GRACE_S)
        for i, _, _ in running.values():
            shutil.rmtree(scratch_dir(results_dir.parent, keys[i]), ignore_errors=True)
        if started:
            ray.shutdown()
