"""Job keys: a stable name for a job's result, from its fields, and the error of a job that failed.

A job is a frozen dataclass of plain data; its key is ``LABEL-DIGEST`` of its
fields, so a resumed run finds the results it already has. Fields added after
results were saved are marked so that those results keep their keys. Used by the
executor (:mod:`pgmarl_sumo.runs.executor`) and by whatever builds jobs
(:mod:`pgmarl_sumo.sumo.config`), which therefore need not import the pool.
"""

from __future__ import annotations

import dataclasses
import functools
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


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def plain(value: object) -> object:
    """What :func:`dataclasses.asdict` makes of ``value`` (dataclasses as dicts, within tuples, lists and
    dicts too), without its deep copy of every leaf: the leaves of a job are immutable, and a job holding
    100,000 closures converts in a fraction of the time."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {name: plain(getattr(value, name)) for name in _field_names(type(value))}
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # a named tuple
        return type(value)(*(plain(v) for v in value))
    if isinstance(value, list | tuple):
        return type(value)(plain(v) for v in value)
    if isinstance(value, dict):
        return {plain(k): plain(v) for k, v in value.items()}
    return value


def key_data(job: object) -> dict:
    """A dataclass's fields as a key hashes them (:func:`plain`, as ``asdict``), less its
    :data:`KEYED_WHEN_SET` fields at their default and its :func:`keyed_unless` fields at their former
    value."""
    data = plain(job)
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
