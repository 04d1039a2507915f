"""SUMO's own outputs of one job, kept beside the runner's records.

Each job's SUMO writes, into the job's folder: ``tripinfo.xml`` (every
vehicle, fleet and background, unfinished trips included; XML because
SUMO 1.28's Parquet writer fails on the taxi peer's person records), ``fcd.parquet``
(the fleet's floating-car data, every step), ``ssm.xml`` (the fleet's SSM
conflicts: TTC < 3 s, DRAC > 3 m/s², PET < 2 s) and ``statistics.xml``
(SUMO's run statistics). The helpers here read what the episode record
reports from them.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pandas loads where it is used, so a parser builds without it
    import pandas as pd

FILES: tuple[str, ...] = ("tripinfo.xml", "fcd.parquet", "ssm.xml", "statistics.xml")
#: result keys of SUMO's files (see :func:`read_outputs`)
PREFIX = "sumo:"


def output_args(out_dir: Path, fleet: tuple[str, ...]) -> list[str]:
    """SUMO options writing :data:`FILES` into ``out_dir``."""
    fleet_ids = ",".join(fleet)
    return [
        "--tripinfo-output", str(out_dir / "tripinfo.xml"), "--tripinfo-output.write-unfinished", "true",
        "--fcd-output", str(out_dir / "fcd.parquet"), "--device.fcd.explicit", fleet_ids,
        "--statistic-output", str(out_dir / "statistics.xml"),
        "--device.ssm.explicit", fleet_ids, "--device.ssm.file", str(out_dir / "ssm.xml"),
        "--device.ssm.measures", "TTC DRAC PET", "--device.ssm.thresholds", "3.0 3.0 2.0",
        "--device.ssm.range", "50", "--device.ssm.extratime", "5", "--device.ssm.trajectories", "false",
        "--device.ssm.geo", "false", "--device.ssm.write-positions", "false",
        "--device.ssm.write-lane-positions", "false",
    ]


def read_outputs(out_dir: Path) -> dict[str, pd.DataFrame | str]:
    """The files of :data:`FILES` that SUMO wrote, as ``{"sumo:NAME": frame or text}`` (result entries
    a job can return: Parquet files as DataFrames, XML as text)."""
    import pandas as pd

    out = {}
    for name in FILES:
        path = out_dir / name
        if path.exists():
            out[f"{PREFIX}{name}"] = pd.read_parquet(path) if name.endswith(".parquet") else path.read_text()
    return out


def write_outputs(entries: dict[str, pd.DataFrame | str], folder: Path) -> None:
    """Write :func:`read_outputs` entries back as files into ``folder``."""
    import pandas as pd

    folder.mkdir(parents=True, exist_ok=True)
    for key, value in entries.items():
        path = folder / key.removeprefix(PREFIX)
        if isinstance(value, pd.DataFrame):
            value.to_parquet(path, index=False)
        else:
            path.write_text(value)


def count_ssm_conflicts(path: Path) -> int:
    """Number of ``<conflict>`` records in an SSM output file (0 if absent)."""
    if not path.exists():
        return 0
    try:
        return sum(1 for el in ET.parse(path).getroot().iter("conflict"))
    except ET.ParseError:
        return 0


def background_time_loss(path: Path, fleet_prefix: str) -> float:
    """Summed ``timeLoss`` (s) of the non-fleet vehicles in a tripinfo file (0 if absent)."""
    if not path.exists():
        return 0.0
    return float(sum(float(el.get("timeLoss", 0)) for el in ET.parse(path).getroot().iter("tripinfo")
                     if not el.get("id", "").startswith(fleet_prefix)))
