"""Module docstrings say what a module is for, briefly; the long explanations live in docs/ once."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("pgmarl_sumo", "allocation", "analysis", "sumo_nets")
SOURCES = sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_a_module_docstring_is_short_and_has_no_history(path):
    text = path.read_text()
    doc = ast.get_docstring(ast.parse(text), clean=False) or ""
    assert len(doc.splitlines()) <= 30
    assert "Size:" not in doc
    assert "DESIGN.md" not in text and not DATE.search(text)


def test_the_docs_a_docstring_names_exist():
    named = {m for p in SOURCES for m in re.findall(r"docs/[\w-]+\.md", p.read_text())}
    missing = sorted(m for m in named if not (ROOT / m).is_file())
    assert named and not missing, missing
