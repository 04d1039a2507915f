"""The ``pgmarl-sumo`` entry point: the parser of every command, signals and one-line errors.

Bad input ends with one line on stderr naming the input (the option, for a config
field) and exit code 2, before any compute and with no output written; an input
warning is one ``warning:`` line. Ctrl-C exits 130 and SIGTERM 143, stopping the
workers; the finished jobs of ``run`` stay in ``OUT.partial/`` for ``--resume``.
Only the command named on the line has its options built (the others are listed
by name and summary), so ``--help`` and start-up load no more than that command
needs.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import warnings
from importlib import metadata

from pgmarl_sumo.cli import ablate, edges, paper, replay, run, scenario, sweep, train
from pgmarl_sumo.cli.common import Parser
from pgmarl_sumo.core.errors import InputError, InputWarning
from pgmarl_sumo.core.jobkeys import JobFailed

#: command name → its module (``HELP``, and ``register(sub)`` adding its parser), in --help order
COMMANDS = {"run": run, "edges": edges, "scenario": scenario, "replay": replay, "sweep": sweep,
            "train": train, "paper": paper, "ablate": ablate}


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that workers are stopped and temporary files removed."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of every command, or with ``command`` of that one alone (the others, and
    with ``""`` all, are listed by name and summary, without their options)."""
    parser = Parser(
        prog="pgmarl-sumo", description="Inspection-fleet scheduling: PG-MARL versus planners, on the "
        "paper's grid and in SUMO districts with runtime closures.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in COMMANDS.items():
        if command in (None, name):
            module.register(sub)
        else:
            sub.add_parser(name, help=module.HELP)
    return parser


def _command(argv: list[str]) -> str | None:
    """The command named on the line (its first word), if it is one."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in COMMANDS else None


def _version() -> str:
    try:
        return metadata.version("pgmarl-sumo")
    except metadata.PackageNotFoundError:
        return "unknown"


def _join_dash_values(argv: list[str]) -> list[str]:
    """``--close -EDGE@…`` as ``--close=-EDGE@…`` and ``--sumo-args --OPTION`` as ``--sumo-args=--OPTION``
    (argparse reads a value with a leading '-' and no space as an option)."""
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a in ("--close", "--sumo-args"):
            value = next(it, None)
            if value is not None and value.startswith("-") and ("@" in value or a == "--sumo-args"):
                out.append(f"{a}={value}")
                continue
            out += [a] if value is None else [a, value]
        else:
            out.append(a)
    return out


def _message(exc: InputError, args: argparse.Namespace) -> str:
    from pgmarl_sumo.core.validation import ConfigError

    if isinstance(exc, ConfigError):
        flag = getattr(args, "_flags", {}).get((exc.owner, exc.field))
        if flag:
            return f"{flag}: {exc.problem}"
    return str(exc)


def _warning_lines(fallback):
    """``warnings.showwarning`` printing an :class:`InputWarning` as one line on stderr and other
    warnings with ``fallback``."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, InputWarning):
            print(f"pgmarl-sumo: warning: {message}", file=sys.stderr)
        else:
            fallback(message, category, filename, lineno, file, line)

    return show


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = _join_dash_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args = build_parser(_command(argv) or "").parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed in one line
        return exc.code if isinstance(exc.code, int) else 2
    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        warnings.showwarning = _warning_lines(warnings.showwarning)
        return _call(args)


def _call(args: argparse.Namespace) -> int:
    """Run the command's handler; bad input and failures become one line and an exit code."""
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return args.func(args) or 0
    except InputError as exc:
        print(f"pgmarl-sumo: error: {_message(exc, args)}", file=sys.stderr)
        return 2
    except JobFailed as exc:
        print(f"pgmarl-sumo: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a disk that fills up or goes read-only while writing
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"pgmarl-sumo: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except Terminated:
        print("pgmarl-sumo: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("pgmarl-sumo: interrupted", file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
