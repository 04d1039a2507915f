"""Command-line options derived from the config dataclasses: one home for every default.

:func:`add_options` turns dataclass fields into argparse options — the type
from the annotation, the help from the docstring under the field, the default
from the dataclass — and :func:`build` turns the parsed options back into the
config object, so the CLI restates nothing. Nested configs are reached with a
dotted path (``"q.episodes"``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import typing
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path

from pgmarl_sumo.core.validation import optional_of, type_hints

#: An option: a field path, or (field path, flag).
Spec = str | tuple[str, str]


@cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of dataclass ``cls`` (its bases' too), first paragraph, on one line."""
    docs: dict[str, str] = {}
    for base in reversed(cls.__mro__):
        if base is not cls and dataclasses.is_dataclass(base):
            docs.update(field_docs(base))
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body  # type: ignore[attr-defined]
    for a, b in zip(body, body[1:], strict=False):
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
            docs[a.target.id] = " ".join(b.value.value.strip().split("\n\n")[0].split())
    return docs


def _default(cls: type, name: str) -> object:
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _resolve(cls: type, path: str) -> tuple[type, str, object]:
    """(owner class, field name, default) of a dotted field path."""
    *parents, name = path.split(".")
    default: object = None
    for p in parents:
        default = getattr(default, p) if default is not None else _default(cls, p)
        cls = type(default)
    value = getattr(default, name) if default is not None else _default(cls, name)
    return cls, name, value


def _show(value: object) -> str:
    if isinstance(value, tuple):
        return ",".join(map(str, value)) or "none"
    return "none" if value is None else str(value)


def _optional_float(text: str) -> float | None:
    return None if text.lower() == "none" else float(text)


def _names(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


def add_options(parser: argparse.ArgumentParser, cls: type, specs: Sequence[Spec], *,
                listing: Mapping[str, Sequence[str]] | None = None) -> dict[tuple[str, str], str]:
    """Add one option per field path in ``specs``; returns ``{(class name, field): flag}``.

    ``listing`` names the valid values of comma-separated fields for the help.
    """
    flags = {}
    for spec in specs:
        path, flag = spec if isinstance(spec, tuple) else (spec, "--" + spec.split(".")[-1].replace("_", "-"))
        owner, name, default = _resolve(cls, path)
        tp = type_hints(owner)[name]
        optional, base = optional_of(tp)
        doc = field_docs(owner).get(name, "").replace("``None``", "none").replace("``", "").replace("%", "%%")
        kw: dict = {"dest": path.replace(".", "__"), "default": default,
                    "metavar": flag.lstrip("-").replace("-", "_").upper()}
        if base is bool:
            kw["action"] = "store_true" if default is False else argparse.BooleanOptionalAction
            del kw["metavar"]
        elif typing.get_origin(base) is typing.Literal:
            kw["choices"] = typing.get_args(base)
            del kw["metavar"]
        elif typing.get_origin(base) is tuple:
            kw["type"], kw["metavar"] = _names, "A,B,..."
        elif base is float:
            kw["type"] = _optional_float if optional else float
        elif base is int:
            kw["type"] = int
        elif base is Path:
            kw["type"] = Path
        if listing and path in listing:
            doc += f" Names: {', '.join(listing[path])}."
        if "action" not in kw:
            doc += f" (default: {_show(default)})".replace("%", "%%")
        parser.add_argument(flag, help=doc.strip(), **kw)
        flags[(owner.__name__, name)] = flag
    parser.set_defaults(_flags={**(parser.get_default("_flags") or {}), **flags})
    return flags


def values(cls: type, args: argparse.Namespace, specs: Sequence[Spec]) -> dict[str, object]:
    """The fields of ``cls`` set by the options ``specs``; nested configs built from their defaults."""
    top: dict[str, object] = {}
    nested: dict[str, dict[str, object]] = {}
    for spec in specs:
        path = spec[0] if isinstance(spec, tuple) else spec
        value = getattr(args, path.replace(".", "__"))
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head, fields in nested.items():
        top[head] = dataclasses.replace(_default(cls, head), **fields)  # type: ignore[type-var]
    return top
