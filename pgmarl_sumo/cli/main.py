"""The ``pgmarl-sumo`` entry point: the parser of every command, signals and one-line errors.

Bad input ends with one line on stderr naming the input (the option, for a config
field) and exit code 2, before any compute and with no output written. Ctrl-C exits
130 and SIGTERM 143, stopping the workers; the finished jobs of ``run`` stay in
``OUT.partial/`` for ``--resume``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from importlib import metadata

from pgmarl_sumo.cli import ablate, paper, replay, run, sweep, train
from pgmarl_sumo.cli.common import Parser
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.jobkeys import JobFailed

COMMANDS = (paper, run, train, ablate, replay, sweep)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that workers are stopped and temporary files removed."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command."""
    parser = Parser(
        prog="pgmarl-sumo", description="Inspection-fleet scheduling: PG-MARL versus planners, on the "
        "paper's grid and in SUMO districts with runtime closures.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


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


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = _join_dash_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed in one line
        return exc.code if isinstance(exc.code, int) else 2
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
