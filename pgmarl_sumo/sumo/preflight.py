"""Pre-flight: load a scenario in SUMO once, before any training or worker.

:func:`check_scenario` runs the installed ``sumo`` binary twice with the options the
runner will add: ``--save-configuration`` (SUMO parses the cfg and the options; the
scenario's times are read from the result, :class:`ScenarioInfo`), then two steps
with every route file loaded in full (a truncated file fails here, not an hour
into an episode). SUMO's first error becomes one line, ``SCENARIO: SUMO:
<message>``, raised as :class:`~pgmarl_sumo.core.errors.InputError`. The binary is
about 4× faster than libsumo in a spawned process (``benchmarks/bench_preflight.py``).
A ``.net.xml`` given as the scenario is refused with how to write a ``.sumocfg``.
SUMO runs in a temporary folder, the outputs the configuration names redirected into
it: the pre-flight writes nothing anywhere else.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.adapter import config_files, stamp
from pgmarl_sumo.sumo.sumo_options import sumo_binary, writes_file

#: SUMO's defaults for the options :class:`ScenarioInfo` reports (``sumo --help``).
SUMO_DEFAULTS: dict[str, str] = {"begin": "0", "end": "-1", "step-length": "1", "time-to-teleport": "300"}
#: Seconds the pre-flight may take before it counts as a failure.
TIMEOUT_S = 600.0
#: Options of the load run: quiet, every route read at once, route errors ignored as the runner does.
LOAD_ARGS: tuple[str, ...] = ("--route-steps", "0", "--ignore-route-errors", "true", "--no-step-log", "true",
                              "--duration-log.disable", "true", "--no-warnings", "true")


@dataclass(frozen=True)
class ScenarioInfo:
    """What SUMO reads from a scenario: its times, in seconds.

    Attributes:
        begin_s: simulation start (``begin``).
        step_length_s: seconds per simulation step (``step-length``).
        end_s: the scenario's own end (``end``; ∞ when not set).
        time_to_teleport_s: ``time-to-teleport`` (≤ 0: teleporting disabled).
        mesosim: whether SUMO runs the mesoscopic model (``mesosim``).
    """

    begin_s: float
    step_length_s: float
    end_s: float
    time_to_teleport_s: float
    mesosim: bool = False

    @property
    def teleporting(self) -> bool:
        """Whether SUMO teleports vehicles stuck longer than ``time_to_teleport_s``."""
        return self.time_to_teleport_s > 0


def sumo_error(output: str) -> str:
    """SUMO's first ``Error:`` and the lines that locate it, as one line.

    >>> sumo_error("Warning: x\\nError: input ended\\n In file 'r.xml'\\n At line 6.\\n\\nQuitting.")
    "input ended; In file 'r.xml'; At line 6."
    """
    lines = output.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith("Error:")), None)
    if start is None:
        tail = [line.strip() for line in lines if line.strip()]
        return tail[-1] if tail else "SUMO failed without a message"
    parts = [lines[start].removeprefix("Error:").strip()]
    for line in lines[start + 1 :]:
        if not line.startswith((" ", "\t")) or not line.strip():
            break
        parts.append(line.strip())
    return "; ".join(p for p in parts if p)


def _root_tag(path: Path) -> str:
    """The name of an XML file's root element (read without parsing the rest)."""
    try:
        for _, el in ET.iterparse(path, events=("start",)):
            return el.tag
    except FileNotFoundError:
        raise InputError(f"{path}: scenario file not found") from None
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"{path}: malformed XML ({exc})") from None
    raise InputError(f"{path}: empty file")


def _sumo(scenario: Path, args: Sequence[str], cwd: str) -> None:
    """Run SUMO in ``cwd``; its error becomes an :class:`InputError` naming the scenario."""
    import sumo

    env = {**os.environ, "SUMO_HOME": os.environ.get("SUMO_HOME", sumo.SUMO_HOME)}
    try:
        done = subprocess.run([str(sumo_binary()), *args], capture_output=True, text=True,
                              timeout=TIMEOUT_S, env=env, check=False, cwd=cwd)
    except subprocess.TimeoutExpired:
        raise InputError(f"{scenario}: SUMO: loading took more than {TIMEOUT_S:g} s") from None
    if done.returncode != 0:
        raise InputError(f"{scenario}: SUMO: {sumo_error(done.stderr + done.stdout)}")


def _info(scenario: Path, full: Path) -> ScenarioInfo:
    """The :class:`ScenarioInfo` of the configuration SUMO wrote for ``scenario``."""
    import sumolib
    from sumolib.miscutils import parseTime

    values = {**SUMO_DEFAULTS, **{o.name: o.value for o in sumolib.options.readOptions(str(full))}}
    times = {}
    for name in SUMO_DEFAULTS:
        try:
            times[name] = float(parseTime(values[name]))
        except ValueError:
            raise InputError(f"{scenario}: {name}: not a time: {values[name]!r}") from None
    end = times["end"]
    return ScenarioInfo(begin_s=times["begin"], step_length_s=times["step-length"],
                        end_s=end if end >= 0 else math.inf, time_to_teleport_s=times["time-to-teleport"],
                        mesosim=values.get("mesosim", "false").lower() in ("true", "1", "on", "yes"))


def check_scenario(scenario: str | Path, extra_args: Sequence[str] = ()) -> ScenarioInfo:
    """Load ``scenario`` in SUMO with ``extra_args`` and two steps; see the module docstring. A scenario
    SUMO loaded is not loaded again in this process with the same options while the cfg and the
    files it or ``extra_args`` name stay as they were (a sweep's cells share their scenario)."""
    scenario = Path(scenario)
    tag = _root_tag(scenario)
    inputs = _inputs(scenario, extra_args) if tag in ("configuration", "sumoConfiguration") else None
    if inputs is None:
        return _load(scenario, tag, extra_args)
    return _checked(scenario, tag, tuple(extra_args), stamp(scenario, *inputs))


def _inputs(scenario: Path, extra_args: Sequence[str]) -> list[Path] | None:
    """The files the cfg and ``extra_args`` name, or None where one is missing or the cfg is unreadable
    (SUMO then says what is wrong)."""
    try:
        named = [f for option in ("net-file", "route-files", "additional-files")
                 for f in config_files(scenario, option)]
    except InputError:
        return None
    named += [Path(part) for arg in extra_args for part in arg.split(",") if Path(part).is_file()]
    return named if all(f.is_file() for f in named) else None


@functools.lru_cache(maxsize=64)
def _checked(scenario: Path, tag: str, extra_args: tuple[str, ...], file_stamp: tuple) -> ScenarioInfo:
    return _load(scenario, tag, extra_args)


def _load(scenario: Path, tag: str, extra_args: Sequence[str]) -> ScenarioInfo:
    if tag == "net":
        raise InputError(
            f"{scenario}: a network, not a scenario: give a .sumocfg naming it (net-file) and any "
            f"route files, e.g. one written by: sumo -n {scenario.name} -r ROUTES.rou.xml "
            "--save-configuration scenario.sumocfg")
    if tag not in ("configuration", "sumoConfiguration"):
        raise InputError(f"{scenario}: not a SUMO configuration (root element <{tag}>, "
                         "expected <configuration>)")
    with tempfile.TemporaryDirectory(prefix="pgmarl-sumo-preflight-") as tmp:
        full = Path(tmp) / "full.sumocfg"
        _sumo(scenario, ["-c", str(scenario.resolve()), *extra_args, "--save-configuration", str(full)], tmp)
        info = _info(scenario, full)
        end = info.begin_s + 2 * info.step_length_s
        if info.end_s > info.begin_s:
            end = min(end, info.end_s)
        # the outputs the configuration names go to this folder, as everything of the load run does
        import sumolib

        outputs = [a for o in sumolib.options.readOptions(str(full)) if writes_file(f"--{o.name}")
                   for a in (f"--{o.name}", str(Path(tmp) / f"out-{o.name}"))]
        _sumo(scenario, ["-c", str(full), "--end", f"{end:.3f}", *LOAD_ARGS, *outputs], tmp)
    return info
