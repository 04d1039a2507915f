"""One validation layer for the config dataclasses and the input files.

:func:`check_fields` is called from each config's ``__post_init__``: every
field is checked (and, where lossless, coerced) against its type annotation —
``int`` takes integers only (no bool, no float truncation), ``float`` finite
numbers, ``Literal`` its choices, ``Path`` a path or string, ``tuple[str,
...]`` a sequence of strings (a single string is one item, never its
characters) — and against the ranges the caller names. Errors are
:class:`ConfigError`: one line naming the class and field; the CLI swaps the
field for its option name.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from functools import cache
from pathlib import Path

from pgmarl_sumo.core.errors import InputError

#: Largest side of a grid map (rows or columns).
MAX_MAP_SIDE = 256
#: Largest scenario JSON file, bytes.
MAX_INPUT_BYTES = 16 * 2**20
#: Largest closure schedule or tasks file, bytes (about 100,000 rows).
MAX_TABLE_BYTES = 2 * 2**20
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


def check_file_size(path: str | Path, what: str, limit: int = MAX_INPUT_BYTES) -> None:
    """:class:`InputError` if ``path`` is larger than ``limit`` bytes (missing files pass)."""
    try:
        size = Path(path).stat().st_size
    except OSError:
        return
    if size > limit:
        raise InputError(f"{path}: {what} of {size / 2**20:.1f} MiB is over the {limit / 2**20:g} MiB limit")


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
