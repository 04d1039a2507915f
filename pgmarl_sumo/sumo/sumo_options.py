"""A user's extra SUMO options (``--sumo-args``, a sweep's ``sumo_args``): split, and those the runner owns
refused by name.

The runner sets the seed, the times, the scale of the demand, the safety checks and
every output of a job itself (:func:`~pgmarl_sumo.sumo.job.sumo_command`); SUMO refuses
an option given twice, and an output option would write a user's file. So
:func:`owned_problem` refuses, before the pre-flight, every option of a job's command
line, every option of SUMO's configuration and output sections and every other option
that names a file SUMO writes, with the project's option where there is one. SUMO's
options, their sections and their one-letter synonyms come from ``sumo --help``.
"""

from __future__ import annotations

import functools
import re
import shlex
import subprocess
from collections.abc import Sequence
from pathlib import Path

#: The project's option for each SUMO option it sets from one.
PROJECT_OPTION: dict[str, str] = {
    "--seed": "--seed", "--random": "--seed", "--begin": "--begin", "--end": "--horizon",
    "--scale": "--demand",
    "--configuration-file": "the SCENARIO argument (a .sumocfg)",
    "--additional-files": "--vtype-file, or the additional files the scenario's .sumocfg names",
}
_LINE = re.compile(r"^  (?:(-[A-Za-z]), )?(--[\w.:-]+)(?: (\S+))?")


def sumo_binary() -> Path:
    """The ``sumo`` binary of the installed eclipse-sumo wheel."""
    import sumo

    return Path(sumo.SUMO_HOME) / "bin" / "sumo"


@functools.cache
def sumo_options() -> dict[str, tuple[str, str, str]]:
    """SUMO's options as ``{name: (long name, section, value type)}`` (type ``""`` for a switch), with an
    entry for each one-letter synonym (``-e``) too, from the installed binary's ``--help``."""
    text = subprocess.run([str(sumo_binary()), "--help"], capture_output=True, text=True, timeout=60,
                          check=False).stdout
    out: dict[str, tuple[str, str, str]] = {}
    section = ""
    for line in text.splitlines():
        if re.fullmatch(r"[A-Z][\w ]* Options:", line):
            section = line.removesuffix(" Options:")
        elif (m := _LINE.match(line)) and section:
            short, name, kind = m.groups()
            out[name] = (name, section, kind or "")
            if short:
                out[short] = out[name]
    return out


@functools.cache
def runner_options() -> frozenset[str]:
    """Every option a job's command line sets (any strategy, any settings)."""
    from pgmarl_sumo.sumo.job import Job, sumo_command, taxi_args

    job = Job(strategy="sumo-taxi", episode=0, seed=0, sumocfg="x.sumocfg", tasks=(), depots=(), closures=(),
              static_closures=(), additional_files=("x.add.xml",), demand=2.0)
    return frozenset(a for a in (*sumo_command(job), *taxi_args(job, ("v",))) if a.startswith("-"))


def writes_file(name: str) -> bool:
    """Whether SUMO option ``name`` (long, ``--`` and all) names a file SUMO writes."""
    _, section, kind = sumo_options().get(name, ("", "", ""))
    if name.endswith(".file"):  # a device's output file (device.ssm.file), typed STR
        return True
    return kind == "FILE" and "input" not in name and (
        section == "Output" or re.search(r"[.-]output$|(^--|-)log$", name) is not None)


def split_sumo_args(text: str) -> tuple[str, ...]:
    """``--sumo-args``'s text as SUMO's arguments (shell quoting); ``ValueError`` says what is wrong."""
    try:
        return tuple(shlex.split(text))
    except ValueError as exc:
        raise ValueError(f"{text!r}: {str(exc).lower()} (quote as in a shell)") from None


def owned_problem(args: Sequence[str]) -> str | None:
    """Why ``args`` may not be passed to SUMO (an option the runner owns or one that writes a file), or
    None."""
    options = sumo_options()
    values = iter(args)
    for arg in values:
        name, eq, _ = arg.partition("=")
        if name not in options:
            continue  # a value, or an option SUMO does not know, which the pre-flight reports
        long, section, kind = options[name]
        shown = name if long == name else f"{name} ({long})"
        if long in PROJECT_OPTION:
            return f"{shown}: the runner sets it; use {PROJECT_OPTION[long]}"
        if section in ("Configuration", "Output") or writes_file(long):
            return f"{shown}: the runner writes SUMO's outputs itself"
        if long in runner_options():
            return f"{shown}: the runner sets it for every job"
        if kind and not eq:
            next(values, None)  # its value, which may look like an option (-1, -E4F4)
    return None
