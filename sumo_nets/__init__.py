"""Bundled SUMO district scenarios and how to find them.

Each scenario is a folder ``sumo_nets/<name>/`` holding ``<name>.net.xml``,
``<name>.rou.xml`` (seeded background traffic), ``<name>.closures.xml`` (a
SUMO rerouter) and ``<name>.sumocfg`` referencing them by relative path, plus
``closures.csv``: an example ``target,begin_s,end_s`` schedule, the runtime
closures of any scenario that has one beside its ``.sumocfg`` unless others are
given. ``python -m pgmarl_sumo.sumo_nets.generate`` rebuilds them; see that
module for what each contains and how district10's junctions map to
:data:`pgmarl_sumo.grid.maps.PAPER_MAP` cells.

>>> scenario_path().name
'district10.sumocfg'
"""

from __future__ import annotations

from pathlib import Path

from pgmarl_sumo.core.errors import InputError

#: Names of the bundled scenarios.
BUNDLED: tuple[str, ...] = ("district10", "irregular")
#: The scenario ``pgmarl-sumo run`` uses when none is given.
DEFAULT_SCENARIO = "district10"

_ROOT = Path(__file__).resolve().parent


def scenario_dir(name: str = DEFAULT_SCENARIO) -> Path:
    """Folder of bundled scenario ``name``; :class:`InputError` lists the valid names."""
    if name not in BUNDLED:
        valid = ", ".join(BUNDLED)
        raise InputError(f"scenario: unknown bundled scenario {name!r}; valid: {valid}")
    return _ROOT / name


def scenario_path(name: str = DEFAULT_SCENARIO) -> Path:
    """The ``.sumocfg`` of bundled scenario ``name``."""
    return scenario_dir(name) / f"{name}.sumocfg"


def resolve_scenario(scenario: str | Path) -> Path:
    """The ``.sumocfg`` a bundled name or a path names; :class:`InputError` if it names neither."""
    path = Path(scenario)
    if str(scenario) in BUNDLED and not path.exists():
        return scenario_path(str(scenario))
    if not path.is_file():
        raise InputError(f"{path}: scenario file not found (bundled: {', '.join(BUNDLED)})")
    return path


def example_schedule(scenario: Path) -> Path | None:
    """The scenario's example closure schedule: the ``closures.csv`` beside its ``.sumocfg``, if any."""
    path = Path(scenario).parent / "closures.csv"
    return path if path.is_file() else None
