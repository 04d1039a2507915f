"""Run jobs in worker processes: deaths detected, results persisted per job, resumable.

A job is plain picklable data with a stable key (:mod:`pgmarl_sumo.core.jobkeys`);
the job function is a module-level ``fn(job) -> dict`` of JSON scalars and
DataFrames. :func:`run_jobs` runs the jobs in at most ``workers`` worker
interpreters (``python -c``: the caller's ``__main__`` is never re-imported), one
job at a time each; a :class:`WorkerPool` keeps its workers from one run to the
next. Each result is saved as it completes (``results/KEY.json`` and
``results/KEY.NAME.parquet``, never pickle); with ``resume`` the jobs whose result
is there are not run again, and a damaged one is computed again. A worker that dies
before its result is saved, or whose job makes no progress (:mod:`~pgmarl_sumo.core.heartbeat`)
for ``job_timeout`` seconds, is noticed and its job retried up to ``retries`` times,
then reported as an error; workers exit when their parent does, and an exception in
the parent stops them. Another backend (Ray) runs each job on a :class:`JobRunner`
and hands the results back. ``docs/reliability.md`` states the guarantees.
"""

from __future__ import annotations

import importlib
import json
import multiprocessing as mp
import os
import pickle
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from urllib.parse import quote

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm.auto import tqdm

from pgmarl_sumo.core import heartbeat
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import TOOL, is_temporary_sibling, normal_mode, write_bytes_atomic
from pgmarl_sumo.core.jobkeys import scratch_dir

_KEY = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+=-]{0,150}")
_MARKER = "work.json"
#: A worker's program: take the parent's import path (the first block on stdin) before importing anything,
#: so it runs the modules the parent runs whatever its working folder holds (``-P``: none prepended).
_CHILD = ("import json, sys; b = sys.stdin.buffer; sys.path[:] = json.loads(b.read(int.from_bytes(b.read(8), "
          "'big'))); from pgmarl_sumo.runs.executor import _child; _child()")
#: Seconds a stopped worker gets between SIGTERM and SIGKILL.
STOP_GRACE_S = 3.0
#: A temporary result file older than this is left over from a stopped save, not one being written.
STRAY_AGE_S = 600.0


class WorkMismatch(InputError):
    """A work folder that another configuration wrote: resuming it would mix, or lose, its jobs."""

    def __init__(self, work: Path, fields: Sequence[str]) -> None:
        super().__init__(f"{work}: holds the finished jobs of another configuration (it differs in "
                         f"{', '.join(fields)}); --resume continues only the run that wrote it: give that "
                         "run's options, or another --out")
        self.work, self.fields = work, tuple(fields)


def _marker(work: Path) -> dict | None:
    """The work folder's record of who made it (None: not a work folder of ours)."""
    try:
        data = json.loads((work / _MARKER).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("tool") == TOOL else None


def _holds_work(work: Path) -> bool:
    """Whether ``work`` holds anything a run finished (a result, a trained policy, a cell's files), not
    only its marker, logs, scratch folders and the temporary files of stopped saves."""
    for path in work.rglob("*"):
        rel = path.relative_to(work)
        if rel.parts[0] in ("logs", "scratch") or rel == Path(_MARKER) or path.is_dir() \
                or is_temporary_sibling(path.name):
            continue
        return True
    return False


def open_work(work: Path, *, resume: bool, fingerprint: Mapping[str, str] | None = None) -> Path:
    """Create (or, with ``resume``, reopen) the work folder; refuse to mix runs silently.

    A folder holding finished work opens only with ``resume``, and then, when ``fingerprint`` (a digest
    per setting of the configuration) is given, only for the configuration that wrote it: another one
    raises :class:`WorkMismatch` naming the settings that differ, before anything in the folder changes.
    With ``fingerprint`` None (a sweep, whose job keys tell its jobs apart) nothing is compared.
    """
    work = Path(work)
    try:
        work.resolve()
    except (RuntimeError, OSError) as exc:  # a symlink loop (RuntimeError before Python 3.13)
        raise InputError(f"{work}: cannot be resolved ({exc})") from None
    if (work.exists() or work.is_symlink()) and not work.is_dir():
        raise InputError(f"{work}: exists and is not a folder")
    results = work / "results"
    marker = _marker(work)
    if work.exists() and marker is None and any(work.iterdir()):
        raise InputError(f"{work}: exists and was not made by {TOOL}; refusing to use it")
    if work.exists() and _holds_work(work):
        if not resume:
            raise InputError(f"{work}: holds results of an interrupted run; --resume continues it "
                             "(or remove the folder)")
        if fingerprint is not None:
            before = (marker or {}).get("fingerprint")
            if not isinstance(before, dict):
                raise WorkMismatch(work, ["its configuration, which it does not record (written by an "
                                          "earlier version)"])
            differ = sorted(k for k in {*before, *fingerprint} if before.get(k) != fingerprint.get(k))
            if differ:
                raise WorkMismatch(work, differ)
    for sub in (work, results):
        if not sub.exists():
            sub.mkdir(parents=True)
            normal_mode(sub, folder=True)
    # the temporary file of a save a stop cut short before its rename; a fresh one may be another
    # process's save in flight (a --report while the run goes on)
    for stray in results.glob(".*"):
        try:
            if is_temporary_sibling(stray.name) and time.time() - stray.stat().st_mtime > STRAY_AGE_S:
                stray.unlink()
        except FileNotFoundError:  # renamed or removed meanwhile by the process that wrote it
            pass
    record = {"tool": TOOL, "kind": "work folder"}
    if fingerprint is not None:
        record["fingerprint"] = dict(fingerprint)
    (work / _MARKER).write_text(json.dumps(record, indent=1, sort_keys=True))
    return work


def remove_work(work: Path) -> None:
    """Delete a work folder this module made (and nothing else)."""
    if (Path(work) / _MARKER).exists():
        shutil.rmtree(work, ignore_errors=True)


def _frame_file(folder: Path, key: str, name: str) -> Path:
    """Where frame ``name`` of result ``key`` is kept: the name percent-encoded, so that a ``:`` (as in
    ``sumo:fcd.parquet``) or a separator never reaches the file system."""
    return folder / f"{key}.{quote(name, safe='._-')}.parquet"


def save_result(folder: Path, key: str, result: dict) -> None:
    """Persist one result: frames as Parquet first, then the JSON of scalars (its presence marks done)."""
    scalars, frames = {}, []
    for name, value in result.items():
        if isinstance(value, pd.DataFrame):
            write_bytes_atomic(_frame_file(folder, key, name),
                               writer=lambda tmp, v=value: v.to_parquet(tmp, index=False))
            frames.append(name)
        else:
            scalars[name] = value
    text = json.dumps({"key": key, "frames": frames, "scalars": scalars},
                      default=lambda o: o.item() if hasattr(o, "item") else str(o))
    write_bytes_atomic(folder / f"{key}.json", text.encode())


def _frames_of(folder: Path, key: str, data: dict) -> list[Path]:
    """The frame files of result ``key`` (results saved before the names were encoded keep theirs)."""
    out = []
    for name in data["frames"]:
        path = _frame_file(folder, key, name)
        out.append(path if path.exists() else folder / f"{key}.{name}.parquet")
    return out


def load_result(folder: Path, key: str) -> dict | None:
    """A persisted result, or None if the job has none (or a damaged one)."""
    try:
        data = json.loads((folder / f"{key}.json").read_text())
        out = dict(data["scalars"])
        for name, path in zip(data["frames"], _frames_of(folder, key, data), strict=True):
            out[name] = pd.read_parquet(path)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return out


def _intact(folder: Path, key: str) -> bool:
    """Whether result ``key`` is whole, as far as can be told without reading its frames: its JSON
    parses and every frame file has a Parquet footer."""
    try:
        data = json.loads((folder / f"{key}.json").read_text())
        for path in _frames_of(folder, key, data):
            pq.read_metadata(path)
    except (OSError, ValueError, KeyError, TypeError, pa.ArrowException):
        return False
    return True


def finished(work: Path, keys: Sequence[str]) -> list[str]:
    """The keys whose result is already in the work folder, whole (what a resumed run will not
    recompute)."""
    results = Path(work) / "results"
    return [k for k in keys if (results / f"{k}.json").exists() and _intact(results, k)]


def _discard_damaged(results_dir: Path, keys: Sequence[str], out: Sequence[dict | None]) -> None:
    """Remove every result that is there but cannot be read, so that its job runs again (its frames are
    written anew before its JSON), and say so on stderr; the files are this module's own."""
    for key, result in zip(keys, out, strict=True):
        done = results_dir / f"{key}.json"
        if result is None and done.exists():
            done.unlink()
            print(f"{TOOL}: {done}: damaged result, computed again", file=sys.stderr)


def _refuse_while_bootstrapping() -> None:
    if getattr(mp.current_process(), "_inheriting", False):
        sys.exit(f"{TOOL}: called while a spawned process re-imports its parent's main module; "
                 "put the calling code under `if __name__ == \"__main__\":`")


class _Worker:
    """A worker process and the job it runs now (``index``, ``attempt``, ``key``, ``log``; index −1: idle).

    The job beats into ``beat`` (:mod:`pgmarl_sumo.core.heartbeat`); ``timed_out`` is the timeout the
    worker was killed after for making no progress (0: it was not)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.index, self.attempt, self.key, self.log = -1, 0, "", Path()
        self.beat, self.given, self.timed_out = Path(), 0.0, 0.0

    @property
    def busy(self) -> bool:
        return self.index >= 0

    def give(self, target: tuple[str, str], job: object, key: str, work: Path, log: Path, index: int,
             attempt: int) -> None:
        """Send the worker its next job (its output goes to ``log``, its heartbeat beside it)."""
        self.index, self.attempt, self.key, self.log = index, attempt, key, log
        self.beat = log.with_suffix(".beat")
        log.write_bytes(b"")
        self.beat.write_bytes(b"")
        self.given, self.timed_out = time.time(), 0.0
        _send(self.proc, pickle.dumps({"target": target, "job": job, "key": key, "work": str(work),
                                       "log": str(log), "beat": str(self.beat)}))

    def done(self, results_dir: Path) -> bool:
        """Whether the job's result is saved, or the worker died without saving it."""
        return (results_dir / f"{self.key}.json").exists() or self.proc.poll() is not None

    def stalled(self, timeout: float | None) -> bool:
        """Whether the running job made no progress for ``timeout`` seconds (None: never); if so the
        worker is killed (SIGKILL: a stopped process takes no other signal), to be collected as dead."""
        if timeout is None or not self.busy or self.proc.poll() is not None:
            return False
        try:
            last = max(self.given, self.beat.stat().st_mtime)
        except FileNotFoundError:
            last = self.given
        if time.time() - last <= timeout:
            return False
        self.proc.kill()
        self.proc.wait()
        self.timed_out = timeout
        return True

    def collect(self, results_dir: Path) -> tuple[dict | None, str]:
        """The done job's result, or ``(None, why the worker died)``. The worker is idle again, or ended
        where its job failed or it died: what a failed job leaves behind serves no other."""
        self.index = -1
        self.beat.unlink(missing_ok=True)
        result = load_result(results_dir, self.key)
        if result is None or result.get("error"):
            self.retire()
        if result is not None:
            return result, ""
        if self.timed_out:
            return None, f"no progress for {self.timed_out:g} s (the job timeout): worker killed"
        return None, _death(self.proc.returncode, self.log)

    def retire(self) -> None:
        """End the worker (it has no job left)."""
        _stop([self.proc])
        try:
            self.proc.stdin.close()
        except OSError:
            pass


def _death(rc: int, log: Path) -> str:
    if rc < 0:
        what = f"killed by {signal.Signals(-rc).name}" if -rc in signal.valid_signals() else f"signal {-rc}"
    else:
        what = f"exited with code {rc}" if rc else "exited without a result"
    try:
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        lines = []
    return f"worker {what}" + (f" ({lines[-1].strip()[:200]})" if lines else "")


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _check_keys(jobs: Sequence[object], keys: Sequence[str]) -> None:
    if len(keys) != len(jobs) or len(set(keys)) != len(keys):
        raise ValueError("keys must be unique, one per job")
    bad = [k for k in keys if not _KEY.fullmatch(k)]
    if bad:
        raise ValueError(f"job key {bad[0]!r} is not a safe file name")


def run_jobs(fn: Callable[[object], dict], jobs: Sequence[object], keys: Sequence[str], work: Path, *,
             workers: int = 1, retries: int = 0, progress: bool = False, desc: str = "jobs",
             backend: Callable[..., None] | None = None, job_timeout: float | None = None) -> list[dict]:
    """Run ``fn`` on every job not yet done in ``work`` (see the module docstring).

    Returns one result per job, in the order of ``jobs``; ``work`` must come
    from :func:`open_work`. A job silent for ``job_timeout`` seconds (None: no
    limit) is killed as a dead worker. ``backend`` replaces the local worker
    processes, e.g. :func:`pgmarl_sumo.runs.ray_executor.ray_backend`: it is
    called as ``backend(target, jobs, keys, pending, out, results_dir,
    workers=, retries=, bar=, job_timeout=)`` to run the ``pending`` ``(index,
    attempt)`` jobs, saving each result in ``results_dir`` and setting
    ``out[index]``.
    """
    if backend is None:
        with WorkerPool(workers) as pool:
            return pool.run(fn, jobs, keys, work, retries=retries, progress=progress, desc=desc,
                            job_timeout=job_timeout)
    _refuse_while_bootstrapping()
    _check_keys(jobs, keys)
    results_dir = Path(work).resolve() / "results"
    out: list[dict | None] = [load_result(results_dir, k) for k in keys]
    _discard_damaged(results_dir, keys, out)
    pending = deque((i, 0) for i, r in enumerate(out) if r is None)
    with tqdm(total=len(jobs), initial=len(jobs) - len(pending), desc=desc, disable=not progress,
              leave=False) as bar:
        backend((fn.__module__, fn.__qualname__), jobs, keys, pending, out, results_dir, workers=workers,
                retries=retries, bar=bar, job_timeout=job_timeout)
    return out  # type: ignore[return-value]


class WorkerPool:
    """At most ``workers`` worker processes, kept from one :meth:`run` to the next.

    What a job function keeps at module level (a simulator it started, a network it read) serves the
    jobs of later calls too: the stateful-worker mode that training in SUMO rolls out on. A context
    manager: leaving it, or an exception in :meth:`run`, ends every worker; :func:`run_jobs` is one
    call on a fresh pool.
    """

    def __init__(self, workers: int = 1) -> None:
        self.size = max(1, workers)
        self.threads = max(1, (os.cpu_count() or 1) // self.size)
        """Threads of each worker's compiled kernels: the machine's cores shared among the workers."""
        self._workers: list[_Worker] = []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, fn: Callable[[object], dict], jobs: Sequence[object], keys: Sequence[str], work: Path, *,
            retries: int = 0, progress: bool = False, desc: str = "jobs",
            job_timeout: float | None = None) -> list[dict]:
        """:func:`run_jobs` on this pool's workers (local processes only)."""
        _refuse_while_bootstrapping()
        _check_keys(jobs, keys)
        work = Path(work).resolve()
        results_dir, logs = work / "results", work / "logs"
        logs.mkdir(exist_ok=True)
        target = (fn.__module__, fn.__qualname__)
        out: list[dict | None] = [load_result(results_dir, k) for k in keys]
        _discard_damaged(results_dir, keys, out)
        pending = deque((i, 0) for i, r in enumerate(out) if r is None)
        pool = self._workers
        bar = tqdm(total=len(jobs), initial=len(jobs) - len(pending), desc=desc, disable=not progress,
                   leave=False)
        try:
            while pending or any(w.busy for w in pool):
                for w in [w for w in pool if not w.busy and w.proc.poll() is not None]:
                    pool.remove(w)  # ended after its job, or gone while idle
                    w.retire()
                idle = [w for w in pool if not w.busy]
                while pending and (idle or len(pool) < self.size):
                    i, attempt = pending.popleft()
                    if idle:
                        w = idle.pop()
                    else:
                        w = _spawn(logs / f"{keys[i]}.log", self.threads)
                        pool.append(w)
                    w.give(target, jobs[i], keys[i], work, logs / f"{keys[i]}.log", i, attempt)
                time.sleep(0.02)
                for w in pool:
                    w.stalled(job_timeout)
                for w in [w for w in pool if w.busy and w.done(results_dir)]:
                    # the scratch folder first: a stop landing once the job has left the worker leaves none
                    shutil.rmtree(scratch_dir(work, w.key), ignore_errors=True)
                    index, attempt, log = w.index, w.attempt, w.log
                    result, death = w.collect(results_dir)
                    if result is None and attempt < retries:
                        pending.append((index, attempt + 1))
                        continue
                    if result is None:
                        result = {"error": death + (f" after {attempt + 1} attempts" if attempt else "")}
                    else:
                        log.unlink(missing_ok=True)
                    out[index] = result
                    bar.update()
        except BaseException:
            busy = [w.key for w in pool if w.busy]
            self.close()
            for key in busy:
                shutil.rmtree(scratch_dir(work, key), ignore_errors=True)
            raise
        finally:
            bar.close()
        return out  # type: ignore[return-value]

    def close(self) -> None:
        """End every worker, all at once (one grace period)."""
        _stop([w.proc for w in self._workers])
        for w in self._workers:
            w.retire()
        self._workers.clear()


def _spawn(log: Path, threads: int) -> _Worker:
    """A new worker process (its start-up output goes to ``log``) whose compiled kernels run on
    ``threads`` threads, unless ``NUMBA_NUM_THREADS`` is set already."""
    env = {**os.environ}
    env.setdefault("NUMBA_NUM_THREADS", str(max(1, threads)))
    with log.open("wb") as fh:
        proc = subprocess.Popen([sys.executable, "-P", "-c", _CHILD], stdin=subprocess.PIPE, stdout=fh,
                                stderr=subprocess.STDOUT, env=env)
    _send(proc, json.dumps(sys.path).encode())
    return _Worker(proc)


def _send(proc: subprocess.Popen, block: bytes) -> None:
    try:
        proc.stdin.write(len(block).to_bytes(8, "big") + block)
        proc.stdin.flush()
    except (BrokenPipeError, ValueError):
        pass  # the worker died; noticed by poll()


#: The name of a :class:`JobRunner`'s folder, the pid of the process that holds it first.
_RUNNER_FOLDER = re.compile(r"pgmarl-sumo-job-(\d+)-.+")


class JobRunner:
    """Runs jobs one after the other in a worker process of its own with a private work folder, as
    :func:`run_jobs` would (a remote backend's unit, e.g. a Ray actor). A worker whose job failed or
    died is ended, and the next job gets a fresh one. The folder is made in ``base`` (default: the
    system's temporary folder, on the runner's own machine) and named by the runner's pid; a new
    runner removes the folders in ``base`` of runners whose process is gone (killed before
    :meth:`close`)."""

    def __init__(self, base: str | Path | None = None) -> None:
        base = Path(base or tempfile.gettempdir())
        for old in base.glob("pgmarl-sumo-job-*"):
            m = _RUNNER_FOLDER.fullmatch(old.name)
            if m and old.is_dir() and not _alive(int(m[1])):
                shutil.rmtree(old, ignore_errors=True)
        self._folder = tempfile.TemporaryDirectory(prefix=f"pgmarl-sumo-job-{os.getpid()}-", dir=base)
        self.work = Path(self._folder.name)
        self._worker: _Worker | None = None

    def run(self, target: tuple[str, str], job: object, key: str,
            job_timeout: float | None = None) -> tuple[dict | None, str]:
        """``(result, "")``, or ``(None, why)`` when the worker died or made no progress for
        ``job_timeout`` seconds; nothing of it stays here."""
        results, log = self.work / "results", self.work / f"{key}.log"
        results.mkdir(exist_ok=True)
        if self._worker is None or self._worker.proc.poll() is not None:
            self._worker = _spawn(log, 1)  # a remote backend's unit holds one CPU
        w = self._worker
        w.give(target, job, key, self.work, log, 0, 0)
        while not w.done(results):
            w.stalled(job_timeout)
            time.sleep(0.02)
        result, why = w.collect(results)  # an ended worker is replaced at the next job
        shutil.rmtree(results)
        log.unlink(missing_ok=True)
        return result, why

    def close(self) -> None:
        """Remove the folder, then end the worker: a driver that stops waiting for a slow worker to
        end (a remote backend kills its actors after a grace period) leaves no folder behind."""
        self._folder.cleanup()
        if self._worker is not None:
            self._worker.retire()


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (another user's counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_jobs(stdin, jobs: queue.SimpleQueue) -> None:
    """Queue each job the parent sends; exit as soon as the parent's end of our stdin closes (it died,
    stopped us or let us go), whether a job runs or not."""
    while True:
        size = stdin.read(8)
        if len(size) < 8:
            os._exit(1)
        jobs.put(stdin.read(int.from_bytes(size, "big")))


def _child() -> None:
    """Worker entry point: run the jobs the parent sends, one after the other, persisting each result."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stdin = sys.stdin.buffer
    jobs: queue.SimpleQueue = queue.SimpleQueue()
    threading.Thread(target=_read_jobs, args=(stdin, jobs), daemon=True).start()
    while True:
        msg = pickle.loads(jobs.get())
        fd = os.open(msg["log"], os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        heartbeat.start(msg["beat"])
        module, qualname = msg["target"]
        try:  # a target that cannot be imported fails its job, as one that raises does
            fn = importlib.import_module(module)
            for part in qualname.split("."):
                fn = getattr(fn, part)
            result = fn(msg["job"])
        except Exception as exc:
            traceback.print_exc()
            result = {"error": f"{type(exc).__name__}: {exc}"}
        heartbeat.start(None)
        sys.stdout.flush()
        sys.stderr.flush()
        save_result(Path(msg["work"]) / "results", msg["key"], result)
