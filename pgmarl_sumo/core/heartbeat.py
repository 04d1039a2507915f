"""A job's sign of life: the executor's worker names a file, and the job touches it as it progresses.

The executor (:mod:`pgmarl_sumo.runs.executor`) calls :func:`start` as each job
begins; code that runs long in one job (every SUMO step, :mod:`pgmarl_sumo.sumo.sim`)
calls :func:`beat`, which touches the file at most once per :data:`PERIOD_S` and does
nothing outside a worker. A job whose file stays untouched for the job timeout is
taken for hung, killed and retried.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

#: Least seconds between two touches of the file.
PERIOD_S = 1.0
_file: str | None = None
_last = -float("inf")


def start(path: str | Path | None) -> None:
    """Beat into ``path`` from now on (None: no more); the job's first beat."""
    global _file, _last
    _file, _last = (None if path is None else str(path)), -float("inf")
    beat()


def beat() -> None:
    """The job is making progress (a no-op within :data:`PERIOD_S` of the last beat, or outside a job)."""
    global _last
    if _file is None:
        return
    now = time.monotonic()
    if now - _last >= PERIOD_S:
        _last = now
        try:
            os.utime(_file)
        except FileNotFoundError:  # the executor gave up on the job meanwhile
            pass
