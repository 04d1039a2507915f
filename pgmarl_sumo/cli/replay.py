"""``pgmarl-sumo replay OUT --strategy S --episode K``: an animated replay of one episode.

Reads a ``run`` output folder (``episodes.csv``, ``tasks.csv``,
``trajectories.parquet``, ``closures.csv``, ``manifest.json`` and the
scenario's network named there) and writes a GIF (or MP4 with ffmpeg) with
:func:`pgmarl_sumo.analysis.replay.write_replay`. The scenario's own rerouter closures are
shown beside the run-time ones. A GIF written into the folder is added to its
``report.html``.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import pandas as pd

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import write_bytes_atomic
from pgmarl_sumo.core.validation import MAX_MANIFEST_BYTES, MAX_RECORD_BYTES, read_json, read_limited
from pgmarl_sumo.runs.outputs import check_output, is_tool_folder

FILES = ("episodes.csv", "tasks.csv", "trajectories.parquet", "closures.csv", "manifest.json")


def _table(path: Path, **read) -> pd.DataFrame:
    """A record file of the folder, read through the bounded reader; a damaged one is an InputError."""
    data = io.BytesIO(read_limited(path, "record file", MAX_RECORD_BYTES))
    try:
        return pd.read_parquet(data) if path.suffix == ".parquet" else pd.read_csv(data, **read)
    except Exception as exc:  # pandas and pyarrow raise many kinds for damaged bytes
        why = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
        raise InputError(f"{path}: damaged or not a record file ({why})") from None


def load_folder(out: Path) -> dict:
    """The records of a run folder, the scenario's edge segments and every closure."""
    from pgmarl_sumo.runs.sumo_run import edge_segments
    from pgmarl_sumo.sumo.adapter import net_file_of
    from pgmarl_sumo.sumo.rerouters import sumocfg_closures

    if not out.is_dir():
        raise InputError(f"{out}: no such output folder")
    missing = [f for f in FILES if not (out / f).is_file()]
    if missing:
        raise InputError(f"{out}: not a run output folder (missing {', '.join(missing)})")
    manifest = read_json(out / "manifest.json", "manifest", MAX_MANIFEST_BYTES, depth=64)
    try:
        scenario = Path(manifest["config"]["scenario"])
    except (KeyError, TypeError) as exc:
        raise InputError(f"{out / 'manifest.json'}: no config.scenario ({exc})") from None
    if not scenario.is_file():
        raise InputError(f"{out / 'manifest.json'}: scenario {scenario} does not exist")
    closures = _table(out / "closures.csv")
    bundled = pd.DataFrame(sumocfg_closures(scenario).records(), columns=closures.columns)
    return {
        "episodes": _table(out / "episodes.csv", keep_default_na=False),
        "tasks": _table(out / "tasks.csv"),
        "trajectories": _table(out / "trajectories.parquet"),
        "closures": pd.concat([f for f in (closures, bundled) if len(f)] or [closures],
                              ignore_index=True),
        "edges": edge_segments(net_file_of(scenario)),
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
            strategy=args.strategy, episode=args.episode, fps=args.fps))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    path = Path(target)
    if path.resolve().parent == args.out.resolve() and (args.out / "report.html").is_file():
        from pgmarl_sumo.analysis.html import write_report

        write_report(args.out)  # the page embeds the folder's replays
    print(f"wrote {path}")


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
    p = sub.add_parser("replay", help="animated replay (GIF) of one episode of a run folder")
    p.add_argument("out", type=Path, help="a `pgmarl-sumo run` output folder")
    p.add_argument("--strategy", required=True, help="a strategy of the run")
    p.add_argument("--episode", type=int, default=0, help="episode number (0)")
    p.add_argument("--out", dest="file", type=Path,
                   help="file to write, .gif or .mp4 (needs ffmpeg) (OUT/replay_S_K.gif)")
    p.add_argument("--fps", type=_positive, default=8, help="frames per second (8)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing replay file in a run folder (other files are never replaced)")
    p.set_defaults(func=_replay)
