"""The documentation site: its CLI reference is the parser's, and ``mkdocs build --strict`` passes."""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pgmarl_sumo.cli.main import build_parser

ROOT = Path(__file__).resolve().parent.parent
HOOK = ROOT / "docs" / "hooks" / "cli_reference.py"


def _hook():
    spec = importlib.util.spec_from_file_location("cli_reference", HOOK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _all_parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return [parser] + [p for s in subs for child in s.choices.values() for p in _all_parsers(child)]


def test_the_cli_reference_has_every_command_and_option_of_the_parser():
    parser = build_parser()
    page = _hook().render(parser)
    parsers = _all_parsers(parser)
    assert len(parsers) > 6  # the program and its commands
    for p in parsers:
        assert f"## `{p.prog}`" in page, p.prog
        for action in p._actions:
            for option in action.option_strings:
                assert option in page, f"{p.prog} {option}"
        for group in p._action_groups:
            if group._group_actions:
                assert f"\n{group.title}:\n" in page, f"{p.prog}: group {group.title}"


def test_the_cli_reference_lists_subcommands_of_subcommands():
    parser = argparse.ArgumentParser(prog="tool")
    sub = parser.add_subparsers()
    scenario = sub.add_parser("scenario", help="scenarios")
    scenario.add_subparsers().add_parser("new", help="make a | test scenario").add_argument("--junctions")
    page = _hook().render(parser)
    assert "## `tool scenario new` { #scenario-new }" in page and "--junctions" in page
    assert "[`tool scenario new`](#scenario-new) | make a \\| test scenario |" in page


def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs extra is not installed: pip install '.[docs]'")
    pytest.importorskip("material", reason="the docs extra is not installed: pip install '.[docs]'")
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    cli = (site / "cli" / "index.html").read_text()
    assert all(p.prog in cli for p in _all_parsers(build_parser())[1:])
    changelog = (site / "changelog" / "index.html").read_text()
    assert "Keep a Changelog" in changelog and "--8&lt;--" not in changelog
    assert not (site / "hooks").exists()

