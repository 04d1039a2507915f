"""One validation layer for the config dataclasses and the input files.

:func:`check_fields` is called from each config's ``__post_init__``: every
field is checked (and, where lossless, coerced) against its type annotation —
``int`` takes integers only (no bool, no float truncation), ``float`` finite
numbers, ``Literal`` its choices, ``Path`` a path or string, ``tuple[str,
...]`` a sequence of strings (a single string is one item, never its
characters) — and against the ranges the caller names. Errors are
:class:`ConfigError`: one line naming the class and field; the CLI swaps the
field for its option name. Every reader of a user's file reads it through
:func:`read_limited` (or :func:`read_json`), which stops at the limit while reading,
so a file that is endless (``/dev/zero``) or a pipe costs no more than the limit.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import os
import types
import typing
import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path

from pgmarl_sumo.core.errors import InputError

#: Largest side of a grid map (rows or columns).
MAX_MAP_SIDE = 256
#: Largest scenario JSON file, bytes.
MAX_INPUT_BYTES = 16 * 2**20
#: Largest closure schedule or tasks file, bytes (about 100,000 rows).
MAX_TABLE_BYTES = 2 * 2**20
#: Largest file of a scenario's own that the tool reads itself (its rerouter additional files), bytes.
MAX_SCENARIO_BYTES = 256 * 2**20
#: Largest manifest read back (``--from-manifest``, ``--overwrite``'s check); a run's records every closure.
MAX_MANIFEST_BYTES = 64 * 2**20
#: Largest record file of an output folder read back (``replay``), bytes.
MAX_RECORD_BYTES = 512 * 2**20
#: Largest JSON nesting accepted in a scenario file.
MAX_JSON_DEPTH = 16


class ConfigError(InputError):
    """A config field out of range or of the wrong type; ``owner.field`` names it."""

    def __init__(self, owner: str, field: str, problem: str) -> None:
        super().__init__(f"{owner}.{field}: {problem}")
        self.owner, self.field, self.problem = owner, field, problem


@dataclasses.dataclass(frozen=True)
class Range:
    """Allowed interval of a number: ``lo <= x <= hi`` (``lo < x`` with ``open_lo``)."""

    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    allow_inf: bool = False

    def problem(self, x: float) -> str | None:
        if math.isinf(x) and self.allow_inf and (self.hi is None or x > 0):
            return None
        if self.lo is not None and (x <= self.lo if self.open_lo else x < self.lo):
            return f"must be {'greater than' if self.open_lo else 'at least'} {self.lo:g}, got {x!r}"
        if self.hi is not None and x > self.hi:
            return f"must be at most {self.hi:g}, got {x!r}"
        return None


COUNT = Range(1, 10**7)
SEED = Range(0, 2**63 - 1)
UNIT = Range(0.0, 1.0)
POSITIVE_TIME = Range(0.0, 10**9, open_lo=True)
NON_NEGATIVE_TIME = Range(0.0, 10**9)


@cache
def type_hints(cls: type) -> dict[str, object]:
    """The resolved field annotations of ``cls`` (cached)."""
    return typing.get_type_hints(cls)


def optional_of(tp: object) -> tuple[bool, object]:
    """``(True, X)`` for ``X | None``, else ``(False, tp)``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return True, args[0]
    return False, tp


def coerce(value: object, tp: object, rng: Range | None = None) -> object:
    """``value`` checked against annotation ``tp`` (and ``rng``); raises ``ValueError`` with the problem."""
    optional, tp = optional_of(tp)
    if value is None:
        if optional:
            return None
        raise ValueError("must be given, got None")
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ValueError(f"must be an integer, got {value!r}")
        value = int(value)
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"must be a number, got {value!r}")
        value = float(value)
        if math.isnan(value) or (math.isinf(value) and not (rng and rng.allow_inf)):
            raise ValueError(f"must be a finite number, got {value!r}")
    elif tp is str:
        if not isinstance(value, str):
            raise ValueError(f"must be a string, got {value!r}")
    elif tp is Path:
        if not isinstance(value, (str, Path)) or str(value) == "":
            raise ValueError(f"must be a path, got {value!r}")
        return Path(value)
    elif origin is typing.Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ValueError(f"unknown {value!r}; valid: {', '.join(map(str, choices))}")
        return value
    elif origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, (str, bytes)):
            value = (value,)
        try:
            items = tuple(value)  # type: ignore[arg-type]
        except TypeError:
            raise ValueError(f"must be a sequence, got {value!r}") from None
        if len(args) == 2 and args[1] is Ellipsis and args[0] in (str, int, float, Path):
            return tuple(coerce(v, args[0]) for v in items)
        return items
    elif dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, tp):
            raise ValueError(f"must be a {tp.__name__}, got {type(value).__name__}")
        return value
    if rng is not None and isinstance(value, (int, float)):
        problem = rng.problem(value)
        if problem:
            raise ValueError(problem)
    return value


def check_fields(obj: object, **ranges: Range) -> None:
    """Check every field of the frozen dataclass ``obj`` by its annotation and ``ranges``.

    Coerced values (a ``str`` path to ``Path``, a list to a tuple) are written back.
    """
    cls = type(obj)
    hints = type_hints(cls)
    unknown = set(ranges) - set(hints)
    if unknown:
        raise TypeError(f"{cls.__name__}: no field {sorted(unknown)[0]!r}")
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        try:
            new = coerce(value, hints[f.name], ranges.get(f.name))
        except ValueError as exc:
            raise ConfigError(cls.__name__, f.name, str(exc)) from None
        if new is not value:
            object.__setattr__(obj, f.name, new)


def fail(obj: object, field: str, problem: str) -> typing.NoReturn:
    """Raise the :class:`ConfigError` of ``obj.field``."""
    raise ConfigError(type(obj).__name__, field, problem)


def check_names(obj: object, field: str, valid: typing.Iterable[str]) -> None:
    """The tuple field ``obj.field`` is non-empty, without duplicates, each name in ``valid``."""
    names, valid = getattr(obj, field), tuple(valid)
    if not names:
        fail(obj, field, f"name at least one of: {', '.join(valid)}")
    for name in names:
        if name not in valid:
            fail(obj, field, f"unknown {name!r}; valid: {', '.join(valid)}")
    twice = sorted(n for n in set(names) if names.count(n) > 1)
    if twice:
        fail(obj, field, f"names {twice[0]!r} twice")


def _mib(n: int) -> str:
    return f"{n / 2**20:g} MiB"


def read_limited(path: str | Path, what: str, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of ``path``, read up to ``limit``; :class:`InputError` naming the file (and ``what`` it
    is) when it is missing, unreadable or longer. Pipes and devices are read the same way (a FIFO
    without a writer reads as empty instead of blocking)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    chunks, size = [], 0
    try:
        while size <= limit:
            try:
                chunk = os.read(fd, min(limit + 1 - size, 2**20))
            except BlockingIOError:
                break
            except OSError as exc:
                raise InputError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    if size > limit:
        raise InputError(f"{path}: {what} is over the {_mib(limit)} limit")
    return b"".join(chunks)


def read_xml(path: str | Path, what: str = "file", limit: int = MAX_INPUT_BYTES) -> ET.Element:
    """The root of a user's XML file, read through :func:`read_limited`; :class:`InputError` names the file
    if it is missing, too long or malformed."""
    data = read_limited(path, what, limit)
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise InputError(f"{path}: malformed XML ({exc})") from None


def read_text(path: str | Path, what: str, limit: int = MAX_INPUT_BYTES) -> str:
    """:func:`read_limited` decoded as UTF-8 (a byte-order mark dropped); :class:`InputError` otherwise."""
    try:
        return read_limited(path, what, limit).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: {what} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def read_json(path: str | Path, what: str, limit: int = MAX_INPUT_BYTES, depth: int = MAX_JSON_DEPTH,
              **loads) -> object:
    """A user's JSON file, bounded by ``limit`` bytes and ``depth`` levels of nesting; ``loads`` go to
    :func:`json.loads`. Errors are one :class:`InputError` naming the file."""
    text = read_text(path, what, limit)
    try:
        data = json.loads(text, **loads)
        json_depth(data, depth)
    except RecursionError:
        raise InputError(f"{path}: {what} is not valid JSON (nested deeper than {depth} levels)") from None
    except ValueError as exc:
        raise InputError(f"{path}: {what} is not valid JSON ({exc})") from None
    return data


def json_depth(value: object, limit: int = MAX_JSON_DEPTH) -> int:
    """Nesting depth of parsed JSON; ``ValueError`` beyond ``limit``."""
    depth, level = 0, [(value, 1)]
    while level:
        item, d = level.pop()
        depth = max(depth, d)
        if depth > limit:
            raise ValueError(f"nested deeper than {limit} levels")
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else ()
        level += [(c, d + 1) for c in children]
    return depth
