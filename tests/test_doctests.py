"""The examples in the package docstrings run and give what they show."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODULES = sorted(
    ".".join(("pgmarl_sumo", *p.relative_to(ROOT).with_suffix("").parts) if pkg != "pgmarl_sumo"
             else p.relative_to(ROOT).with_suffix("").parts)
    for pkg in ("pgmarl_sumo", "allocation", "analysis")
    for p in (ROOT / pkg).rglob("*.py")
    if ">>>" in p.read_text()
)


def test_some_modules_have_examples():
    assert len(MODULES) >= 3


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
