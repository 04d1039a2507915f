"""The animated replay: frames drawn from the records, and the ``replay`` subcommand's errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from pgmarl_sumo.analysis.replay import point_on_edges, replay_figure, write_replay
from pgmarl_sumo.cli.main import main
from pgmarl_sumo.runs.outputs import manifest_of
from pgmarl_sumo.sumo_nets import scenario_path

EDGES = pd.DataFrame({"edge": ["a", "a", "b"], "x0": [0.0, 10, 10], "y0": [0.0, 0, 0],
                      "x1": [10.0, 10, 10], "y1": [0.0, 10, -10]})


def _records(times=(0.0, 1.0, 2.0, 3.0)) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    rows = [{"time_s": t, "vehicle": "v0", "edge": "a", "x": 3.0 * t, "y": 0.0,
             "strategy": "greedy", "episode": 0} for t in times]
    rows.append({"time_s": 0.0, "vehicle": "v0", "edge": "a", "x": 0.0, "y": 0.0,
                 "strategy": "other", "episode": 0})
    traj = pd.DataFrame(rows)
    tasks = pd.DataFrame({"task_id": ["t0", "t1"], "edge": ["a", "b"], "pos": [5.0, 4.0],
                          "vehicle": ["v0", "v0"], "done_at_s": [1.5, np.nan],
                          "status": ["done", "timeout"], "strategy": "greedy", "episode": 0})
    closures = pd.DataFrame({"target": ["b_0"], "begin_s": [2.0], "end_s": [np.inf],
                             "source": ["--close"]})
    return traj, tasks, closures


def test_point_on_edges_walks_the_edge_shape() -> None:
    points = pd.DataFrame({"edge": ["a", "a", "b", "zz"], "pos": [5.0, 15.0, 99.0, 1.0]})
    xy = point_on_edges(EDGES, points)
    assert xy[:3].tolist() == [[5.0, 0.0], [10.0, 5.0], [10.0, -10.0]]  # clipped at the end
    assert np.isnan(xy[3]).all()


def test_replay_gif_has_a_frame_per_time_and_shows_progress(tmp_path) -> None:
    traj, tasks, closures = _records()
    path = write_replay(EDGES, closures, traj, tasks, tmp_path / "r.gif", strategy="greedy",
                        episode=0, fps=4, dpi=40)
    with Image.open(path) as gif:
        assert gif.n_frames == 4
        frames = []
        for i in range(gif.n_frames):
            gif.seek(i)
            frames.append(np.asarray(gif.convert("RGB"), dtype=int))
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:], strict=False))
    few = write_replay(EDGES, closures, traj, tasks, tmp_path / "few.gif", strategy="greedy",
                       episode=0, max_frames=2, dpi=40)
    with Image.open(few) as gif:
        assert gif.n_frames == 2


def test_replay_has_a_legend_a_clock_and_counts_the_runs_closures_only() -> None:
    traj, tasks, closures = _records()
    wall = pd.DataFrame({"target": ["a"], "begin_s": [0.0], "end_s": [86400.0], "source": ["walls.xml"],
                         "permanent": [True]})
    fig, draw, times = replay_figure(EDGES, pd.concat([closures.assign(permanent=False), wall]), traj, tasks,
                                     strategy="greedy", episode=0, simulated_s=(0.0, 10.0))
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "v0" in legend and "edge closed by the network (1)" in legend  # vehicle colours, the walls
    assert "lane closed during the run" in legend
    draw(1.0)
    title = fig.axes[0].get_title()
    assert "0:00:01 (1 s)" in title and "0 of the run's 1 closure(s) in force" in title  # walls not counted
    draw(3.0)
    assert "1 of the run's 1 closure(s) in force" in fig.axes[0].get_title()
    strip = fig.axes[1]
    assert strip.get_xlim() == (0.0, 10.0) and [t.get_text() for t in strip.get_yticklabels()] == ["b_0"]
    assert strip.lines[-1].get_xdata()[0] == 3.0  # the clock's cursor


def test_replay_rejects_what_it_cannot_draw(tmp_path) -> None:
    traj, tasks, closures = _records()
    with pytest.raises(ValueError, match="no trajectory rows"):
        write_replay(EDGES, closures, traj, tasks, tmp_path / "r.gif", strategy="greedy",
                     episode=3)
    with pytest.raises(ValueError, match=r"\.gif"):
        write_replay(EDGES, closures, traj, tasks, tmp_path / "r.avi", strategy="greedy",
                     episode=0)


def _folder(tmp_path: Path) -> Path:
    """A run folder on district10 whose vehicle drives along one real edge."""
    from pgmarl_sumo.sumo.adapter import edge_segments, net_file_of

    scenario = scenario_path("district10")
    edge = edge_segments(net_file_of(scenario)).iloc[0]
    out = tmp_path / "run"
    out.mkdir()
    t = np.arange(3.0)
    pd.DataFrame({"time_s": t, "vehicle": "insp0", "edge": edge.edge,
                  "x": edge.x0 + (edge.x1 - edge.x0) * t / 2, "y": edge.y0 + (edge.y1 - edge.y0) * t / 2,
                  "strategy": "greedy", "episode": 0}).to_parquet(out / "trajectories.parquet")
    pd.DataFrame({"strategy": ["greedy", "greedy"], "episode": [0, 1],
                  "error": ["", "libsumo crashed"]}).to_csv(out / "episodes.csv", index=False)
    pd.DataFrame({"task_id": ["t0"], "edge": [edge.edge], "pos": [1.0], "vehicle": ["insp0"],
                  "done_at_s": [1.0], "status": ["done"], "strategy": "greedy",
                  "episode": 0}).to_csv(out / "tasks.csv", index=False)
    pd.DataFrame(columns=["target", "begin_s", "end_s", "source"]).to_csv(
        out / "closures.csv", index=False)
    (out / "manifest.json").write_text(json.dumps(manifest_of("run", config={"scenario": str(scenario)})))
    return out


def test_replay_subcommand_writes_the_gif(tmp_path, capsys) -> None:
    out = _folder(tmp_path)
    (out / "report.html").write_text("the run's own page")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["replay", str(out), "--strategy", "greedy", "--episode", "0", "--fps", "5"]) == 0
    with Image.open(out / "replay_greedy_0.gif") as gif:
        assert gif.n_frames == 3
    assert "wrote" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name in before} == before  # nothing rewritten
    assert sorted(set(p.name for p in out.iterdir()) - set(before)) == ["replay_greedy_0.gif", "replays.html"]
    assert 'alt="replay greedy 0"' in (out / "replays.html").read_text()


@pytest.mark.parametrize("args, message", [
    (["--strategy", "pgmarl"], "'pgmarl' is not in"),
    (["--strategy", "greedy", "--episode", "4"], "has episodes 0, 1, not 4"),
    (["--strategy", "greedy", "--episode", "1"], "failed (libsumo crashed)"),
    (["--strategy", "greedy", "--out", "x.mp4"], "ffmpeg"),
])
def test_replay_subcommand_errors_are_one_line(tmp_path, capsys, args, message) -> None:
    from matplotlib.animation import FFMpegWriter

    if "x.mp4" in args and FFMpegWriter.isAvailable():
        pytest.skip("ffmpeg is installed, so MP4 can be written")
    out = _folder(tmp_path)
    args = [str(tmp_path / a) if a == "x.mp4" else a for a in args]
    assert main(["replay", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_replay_replaces_only_its_own_replays(tmp_path, capsys) -> None:
    out = _folder(tmp_path)
    run = ["replay", str(out), "--strategy", "greedy", "--fps", "5"]
    assert main(run) == 0
    assert main(run) == 2 and "exists (--overwrite replaces a replay" in capsys.readouterr().err
    assert main([*run, "--overwrite"]) == 0
    notes = tmp_path / "notes.gif"
    notes.write_text("the user's own file")
    for extra in ([], ["--overwrite"]):
        assert main([*run, "--out", str(notes), *extra]) == 2
        assert notes.read_text() == "the user's own file"
    assert "not a replay in a run folder of ours" in capsys.readouterr().err
    left = sorted(p.name for p in out.iterdir() if p.name.startswith((".", "replay")))
    assert left == ["replay_greedy_0.gif", "replays.html"]  # no temporary file left


def test_replay_subcommand_rejects_a_folder_that_is_not_a_run(tmp_path, capsys) -> None:
    assert main(["replay", str(tmp_path / "missing"), "--strategy", "greedy"]) == 2
    assert "no such output folder" in capsys.readouterr().err
    out = _folder(tmp_path)
    (out / "tasks.csv").unlink()
    assert main(["replay", str(out), "--strategy", "greedy"]) == 2
    assert "missing tasks.csv" in capsys.readouterr().err
    (out / "tasks.csv").write_text("task_id\n")
    (out / "trajectories.parquet").write_bytes((out / "trajectories.parquet").read_bytes()[:40])
    assert main(["replay", str(out), "--strategy", "greedy"]) == 2
    err = capsys.readouterr().err
    assert "trajectories.parquet: damaged or not a record file" in err and len(err.splitlines()) == 1
