"""Job keys: a stable name for a job's result, from its fields, and the error of a job that failed.

A job is a frozen dataclass of plain data; its key is ``LABEL-DIGEST`` of its
fields, so a resumed run finds the results it already has. Fields added after
results were saved are marked so that those results keep their keys. Used by the
executor (:mod:`pgmarl_sumo.runs.executor`) and by whatever builds jobs
(:mod:`pgmarl_sumo.sumo.config`), which therefore need not import the pool.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path


class JobFailed(RuntimeError):
    """A job whose result a caller cannot do without failed (its error says why)."""


#: metadata of a job field added after results were saved: hashed only when set, so they keep their keys
_WHEN_SET = "keyed_when_set"
KEYED_WHEN_SET = {_WHEN_SET: True}
_UNLESS = "keyed_unless"


def keyed_unless(value: object) -> dict:
    """Metadata of a job field added after results were saved whose default is new behaviour: hashed
    unless it holds ``value``, the behaviour those results had, so they keep their keys and results of
    the new default get keys of their own."""
    return {_UNLESS: value}


def former_value(f: dataclasses.Field) -> object:
    """What a :func:`keyed_unless` field held before it existed (``dataclasses.MISSING`` for others):
    the value a record written before the field ran under."""
    return f.metadata.get(_UNLESS, dataclasses.MISSING)


def key_data(job: object) -> dict:
    """A dataclass's fields as a key hashes them (``asdict``), less its :data:`KEYED_WHEN_SET` fields at
    their default and its :func:`keyed_unless` fields at their former value."""
    data = dataclasses.asdict(job)  # type: ignore[call-overload]
    for f in dataclasses.fields(job):  # type: ignore[arg-type]
        unkeyed = f.default if f.metadata.get(_WHEN_SET) else former_value(f)
        if unkeyed is not dataclasses.MISSING and data[f.name] == unkeyed:
            del data[f.name]
    return data


def job_key(label: str, job: object, *extra: object) -> str:
    """``LABEL-DIGEST``: a stable key from the job's fields (``extra`` too, e.g. an input file's hash)."""
    data = key_data(job) if dataclasses.is_dataclass(job) else job
    text = json.dumps([data, *extra], sort_keys=True, default=str)
    return f"{label}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"


def scratch_dir(work: Path, key: str) -> Path:
    """The scratch folder a job may write in (created by the worker, removed when the job ends)."""
    return Path(work).resolve() / "scratch" / key
