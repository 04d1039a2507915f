"""The README is a short front door whose commands and snippets are the ones CI and the tests run."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
CI = (ROOT / ".ci" / "run").read_text()
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
PAGES = sorted((ROOT / "docs").rglob("*.md"))


def section(text: str, heading: str) -> str:
    """The body of the ``## heading`` section of a Markdown text."""
    match = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert match, f"no section '## {heading}'"
    return match.group(1)


def blocks(text: str, language: str) -> list[str]:
    """The fenced code blocks of ``language`` in a Markdown text."""
    return [code for lang, code in FENCE.findall(text) if lang == language]


def test_the_readme_is_a_front_door_without_history():
    assert len(README.splitlines()) <= 250
    assert not re.search(r"\b20\d\d-[01]\d-[0-3]\d\b", README), "a date: history goes to CHANGELOG.md"
    assert not re.search(r"\b\d[\d,]* (fast )?tests\b", README), "a test count"
    for heading in ("Install", "Quickstart", "Strategies", "Reading the report", "Result", "Layout"):
        section(README, heading)


def test_the_readme_links_point_at_files_that_exist():
    targets = [t.split("#")[0] for t in re.findall(r"\]\(([^)\s]+)\)", README) if "://" not in t]
    missing = [t for t in targets if t and not (ROOT / t).exists()]
    assert targets and not missing, missing


def test_the_quickstart_is_the_two_commands_ci_runs_in_order():
    first, second = blocks(section(README, "Quickstart"), "bash")  # exactly two
    first, second = first.strip(), second.strip()
    assert second.endswith(" && .venv/bin/pytest -q")
    install_first = first[:first.index(" && .venv/bin/pgmarl-sumo run")]
    install_second = second.removesuffix(" && .venv/bin/pytest -q")
    assert install_first == "python3 -m venv .venv && .venv/bin/pip install ."
    lines = CI.splitlines()
    run = f"{install_first} && .venv/bin/pgmarl-sumo run "
    run_line = next(i for i, line in enumerate(lines) if line.startswith(run))
    install_line = lines.index(install_second)
    test_line = lines.index(".venv/bin/pytest -q")
    assert run_line < install_line < test_line  # the order a fresh machine runs them in
    assert lines.index(".venv/bin/ruff check .") < test_line
    assert any(line.startswith(".venv/bin/mkdocs build --strict") for line in lines)


@pytest.mark.parametrize("path", [ROOT / "README.md", *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_snippet_compiles(path):
    for code in blocks(path.read_text(), "python"):
        compile(code, str(path), "exec")


@pytest.mark.slow
def test_the_readme_env_snippet_runs_an_episode(tmp_path):
    (code,) = blocks(section(README, "An environment for RL"), "python")
    (tmp_path / "env_snippet.py").write_text(code + "assert not env.agents\n")
    done = subprocess.run([sys.executable, "env_snippet.py"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
