"""``pgmarl-sumo replay OUT --strategy S --episode K``: an animated replay of one episode.

Reads a ``run`` output folder (``episodes.csv``, ``tasks.csv``,
``trajectories.parquet``, ``closures.csv``, ``manifest.json`` and the
scenario's network, found from wherever the folder is now) and writes a GIF
(or MP4 with ffmpeg) with :func:`pgmarl_sumo.analysis.replay.write_replay`. The
scenario's own rerouter closures are shown beside the run-time ones. It writes
only new files: the replay, and beside a replay written into the folder the
page of the folder's replays (``replays.html``); the run's own files, its
``report.html`` included, are never rewritten.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path
from typing import TYPE_CHECKING

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import write_bytes_atomic
from pgmarl_sumo.core.validation import MAX_MANIFEST_BYTES, MAX_RECORD_BYTES, read_json, read_limited
from pgmarl_sumo.runs.outputs import check_output, is_tool_folder

if TYPE_CHECKING:
    import pandas

HELP = "animated replay (GIF) of one episode of a run folder"

FILES = ("episodes.csv", "tasks.csv", "trajectories.parquet", "closures.csv", "manifest.json")


def _table(path: Path, **read) -> pandas.DataFrame:
    """A record file of the folder, read through the bounded reader; a damaged one is an InputError."""
    import pandas as pd

    data = io.BytesIO(read_limited(path, "record file", MAX_RECORD_BYTES))
    try:
        return pd.read_parquet(data) if path.suffix == ".parquet" else pd.read_csv(data, **read)
    except Exception as exc:  # pandas and pyarrow raise many kinds for damaged bytes
        why = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
        raise InputError(f"{path}: damaged or not a record file ({why})") from None


def load_folder(out: Path) -> dict:
    """The records of a run folder, the scenario's edge segments, every closure (with ``permanent``)
    and the simulated time."""
    from pgmarl_sumo.runs.manifest import input_path
    from pgmarl_sumo.runs.sumo_run import closure_kinds
    from pgmarl_sumo.sumo.adapter import edge_segments, net_file_of
    from pgmarl_sumo.sumo.rerouters import sumocfg_closures

    if not out.is_dir():
        raise InputError(f"{out}: no such output folder")
    missing = [f for f in FILES if not (out / f).is_file()]
    if missing:
        raise InputError(f"{out}: not a run output folder (missing {', '.join(missing)})")
    manifest_file = out / "manifest.json"
    manifest = read_json(manifest_file, "manifest", MAX_MANIFEST_BYTES, depth=64)
    try:
        recorded = manifest["config"]["scenario"]
    except (KeyError, TypeError) as exc:
        raise InputError(f"{manifest_file}: no config.scenario ({exc})") from None
    scenario = input_path(manifest_file, manifest, "scenario", recorded)
    if not scenario.is_file():
        raise InputError(f"{manifest_file}: scenario {scenario} does not exist")
    trajectories = _table(out / "trajectories.parquet")
    horizon = manifest["config"].get("horizon_s")
    simulated = tuple(manifest.get("simulated_s") or
                      (0.0, horizon if horizon is not None else float(trajectories["time_s"].max())))
    return {
        "episodes": _table(out / "episodes.csv", keep_default_na=False),
        "tasks": _table(out / "tasks.csv"),
        "trajectories": trajectories,
        "closures": closure_kinds(_table(out / "closures.csv"), sumocfg_closures(scenario), simulated),
        "edges": edge_segments(net_file_of(scenario)),
        "simulated_s": simulated,
    }


def _replay(args: argparse.Namespace) -> None:
    from pgmarl_sumo.analysis.replay import write_replay

    data = load_folder(args.out)
    episodes = data["episodes"]
    names = list(episodes["strategy"].drop_duplicates())
    if args.strategy not in names:
        raise InputError(f"--strategy: {args.strategy!r} is not in {args.out / 'episodes.csv'} "
                         f"(has {', '.join(names)})")
    ran = episodes[episodes["strategy"] == args.strategy]
    if args.episode not in set(ran["episode"]):
        raise InputError(f"--episode: {args.strategy} has episodes "
                         f"{', '.join(map(str, sorted(ran['episode'])))}, not {args.episode}")
    error = str(ran.loc[ran["episode"] == args.episode, "error"].iloc[0])
    if error:
        raise InputError(f"--episode: {args.strategy} episode {args.episode} failed ({error})")
    target = args.file or args.out / f"replay_{args.strategy}_{args.episode}.gif"
    check_output(target, overwrite=args.overwrite, kind="file", ours=(is_replay, "a replay in a run folder"))
    try:
        write_bytes_atomic(target, writer=lambda tmp: write_replay(
            data["edges"], data["closures"], data["trajectories"], data["tasks"], tmp,
            strategy=args.strategy, episode=args.episode, fps=args.fps, simulated_s=data["simulated_s"]))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    path = Path(target)
    print(f"wrote {path}")
    if path.resolve().parent == args.out.resolve() and path.suffix == ".gif":
        from pgmarl_sumo.analysis.html import write_replays

        print(f"wrote {write_replays(args.out)}")


def is_replay(path: Path) -> bool:
    """Whether ``path`` is a replay this command wrote: ``replay_*.gif`` or ``.mp4`` in a run folder."""
    return path.name.startswith("replay_") and path.suffix in (".gif", ".mp4") and is_tool_folder(path.parent)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def register(sub) -> None:
    """Add the ``replay`` command."""
    p = sub.add_parser("replay", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}, written beside it: "
                       "the run's own files are never rewritten.")
    p.add_argument("out", type=Path, help="a `pgmarl-sumo run` output folder")
    which = p.add_argument_group("episode")
    which.add_argument("--strategy", required=True, help="a strategy of the run")
    which.add_argument("--episode", type=int, default=0, help="episode number (0)")
    output = p.add_argument_group("output")
    output.add_argument("--out", dest="file", type=Path,
                        help="file to write, .gif or .mp4 (needs ffmpeg) (OUT/replay_S_K.gif)")
    output.add_argument("--fps", type=_positive, default=8, help="frames per second (8)")
    output.add_argument("--overwrite", action="store_true",
                        help="replace an existing replay file in a run folder (no other file is replaced)")
    p.set_defaults(func=_replay)
