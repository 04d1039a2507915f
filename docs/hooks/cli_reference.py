"""MkDocs hook: the CLI reference page, rendered from the parser at every build.

``cli.md`` is not a file of the repository. Each build asks
:func:`pgmarl_sumo.cli.main.build_parser` for every command and subcommand and writes its
``--help`` text (usage, option groups, defaults) on one page, so the reference cannot drift
from the code. Registered in ``mkdocs.yml`` under ``hooks``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from contextlib import contextmanager

PAGE = "cli.md"
WIDTH = 100  # columns of the rendered --help text

INTRO = """# CLI reference

Every command of `pgmarl-sumo`, as its `--help` prints it. This page is generated from the
parser when the documentation is built, so it is the installed version's own text. Every
option of `run`, `train` and `paper` is a field of a typed config (`RunConfig`, `PaperConfig`,
`QConfig`, `RewardConfig`): the help shows the field's docstring and default, and a bad value
is refused in one line naming the option, exit code 2, before any compute.
"""


def commands(parser: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.ArgumentParser, str]]:
    """Every subcommand under ``parser`` as (name after the program, parser, one-line help), depth
    first in the parser's order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, sub, helps.get(name, "")
                for deeper, subsub, text in commands(sub):
                    yield f"{name} {deeper}", subsub, text


def anchor(name: str) -> str:
    """The heading id of a command on the page: ``run``, ``scenario-new``."""
    return name.replace(" ", "-")


@contextmanager
def _columns(width: int) -> Iterator[None]:
    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if before is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = before


def _cell(text: str) -> str:
    """``text`` inside a Markdown table cell."""
    return text.replace("|", r"\|")


def render(parser: argparse.ArgumentParser) -> str:
    """The reference page in Markdown: a table of the commands, then each one's ``--help``."""
    found = list(commands(parser))
    lines = [INTRO, "| command | what it does |", "| --- | --- |"]
    lines += [f"| [`{parser.prog} {name}`](#{anchor(name)}) | {_cell(text)} |" for name, _, text in found]
    with _columns(WIDTH):
        sections = [(parser, parser.prog, "")] + [(sub, anchor(name), text) for name, sub, text in found]
        for command, heading_id, text in sections:
            lines += ["", f"## `{command.prog}` {{ #{heading_id} }}", "", text, "", "```text",
                      command.format_help().rstrip(), "```"]
    return "\n".join(lines) + "\n"


def on_files(files, config):
    """Add the generated page to the site's files (mkdocs' ``on_files`` event)."""
    from mkdocs.structure.files import File

    from pgmarl_sumo.cli.main import build_parser

    files.append(File.generated(config, PAGE, content=render(build_parser())))
    return files
