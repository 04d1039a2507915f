"""The paper run end to end: files, replay, determinism."""

import json

import numpy as np
import pandas as pd

from pgmarl_sumo.core.topology import ACTIONS
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.maps import GridMap, load_scenarios
from pgmarl_sumo.runs.paper import run_paper

FILES = ["train_log.csv", "eval.csv", "timing.csv", "trajectories.csv", "scenarios.json",
         "summary.md", "policy.npz", "fig2_training_steps.png", "fig3_training_collisions.png",
         "fig4_total_steps.png", "fig5_compute_time.png", "fig6_collisions.png"]


def test_output_folder_has_every_file_and_column(short_paper_run):
    _, out = short_paper_run
    for name in FILES:
        assert (out / name).stat().st_size > 0, name
    assert list(pd.read_csv(out / "train_log.csv").columns)[:6] == [
        "episode", "epsilon", "total_steps", "collisions", "makespan", "return"]
    ev = pd.read_csv(out / "eval.csv")
    assert {"strategy", "iteration", "total_steps", "static_collisions", "agent_collisions",
            "collisions", "makespan", "success", "exec_s"} <= set(ev.columns)
    assert sorted(ev.strategy.unique()) == ["greedy", "hungarian-bfs", "pgmarl"]
    assert (ev.collisions == ev.static_collisions + ev.agent_collisions).all()
    tr = pd.read_csv(out / "trajectories.csv", keep_default_na=False)
    assert list(tr.columns) == ["strategy", "iteration", "t", "agent", "row", "col", "action", "target"]
    summary = (out / "summary.md").read_text()
    assert "| Auction+BFS |" in summary and "claims" in summary


def test_replaying_trajectories_reproduces_eval(short_paper_run):
    _, out = short_paper_run
    scenarios = load_scenarios(out / "scenarios.json")
    ev = pd.read_csv(out / "eval.csv")
    tr = pd.read_csv(out / "trajectories.csv", keep_default_na=False)
    code = {a: i for i, a in enumerate(ACTIONS)}
    for (strategy, it), rows in tr.groupby(["strategy", "iteration"]):
        s = scenarios[it]
        grid = GridMap(s.map)
        env = FleetEnv(grid.topology)
        env.reset(grid.nodes(s.agents), grid.nodes(s.tasks))
        for t, step in rows.groupby("t"):
            cells = step.sort_values("agent")[["row", "col"]].to_numpy()
            assert (grid.nodes(cells) == env.pos).all(), (strategy, it, t)
            acts = step.sort_values("agent").action.tolist()
            if acts[0] == "":
                break
            env.step(np.array([code[a] for a in acts]))
        row = ev[(ev.strategy == strategy) & (ev.iteration == it)].iloc[0]
        assert env.total_steps == row.total_steps
        assert env.static_collisions == row.static_collisions
        assert env.agent_collisions == row.agent_collisions
        assert env.finished == row.success


def test_one_seed_gives_identical_outputs(short_paper_cfg, short_paper_run, tmp_path):
    first, out = short_paper_run
    again = run_paper(short_paper_cfg, progress=False)
    pd.testing.assert_frame_equal(first.train_log, again.train_log)
    cols = [c for c in first.eval.columns if c != "exec_s"]
    pd.testing.assert_frame_equal(first.eval[cols], again.eval[cols])
    pd.testing.assert_frame_equal(first.trajectories, again.trajectories)
    np.testing.assert_array_equal(first.policy.q, again.policy.q)
    other = run_paper(short_paper_cfg.__class__(tests=6, seed=4, q=short_paper_cfg.q), progress=False)
    assert not first.train_log.equals(other.train_log), "another seed must change the run"


def test_given_scenarios_are_the_tests(short_paper_cfg, short_paper_run, tmp_path):
    _, out = short_paper_run
    data = json.loads((out / "scenarios.json").read_text())
    data["scenarios"] = data["scenarios"][:2]
    path = tmp_path / "two.json"
    path.write_text(json.dumps(data))
    report = run_paper(short_paper_cfg, load_scenarios(path), progress=False)
    assert report.eval.groupby("strategy").size().tolist() == [2, 2, 2]


def test_pgmarl_runs_beside_its_no_learning_control(short_paper_run):
    report, out = short_paper_run
    reference = pd.read_csv(out / "reference.csv")
    control = reference[reference.strategy == "pgmarl:no-learning"]
    assert len(control) == len(report.scenarios)
    assert "pgmarl:no-learning" in (out / "summary.md").read_text()

