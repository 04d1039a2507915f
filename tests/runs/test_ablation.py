"""A tiny ablation run writes every file; variants and settings behave as documented."""

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, sample_scenario
from pgmarl_sumo.grid.shield import Shielded
from pgmarl_sumo.runs.ablation import (
    VARIANTS,
    LearnedPolicy,
    StudyConfig,
    make_variant_strategy,
    run_study,
    scaled_setting,
    variant,
)

CSV_COLUMNS = {"setting", "variant", "seed", "iteration", "total_steps", "static_collisions",
               "agent_collisions", "collisions", "makespan", "success", "exec_s", "vetoes",
               "yields", "steps_bound", "makespan_bound"}


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    cfg = StudyConfig(variants=("paper", "next-hop+decay+shield"), seeds=2, episodes=40,
                      tests=3, references=("hungarian-bfs", "hungarian-pp"))
    report = run_study(cfg)
    return report, report.save(tmp_path_factory.mktemp("abl") / "out")


def test_tiny_study_writes_every_file_with_the_required_columns(tiny_study):
    report, out = tiny_study
    for name in ("ablation.csv", "training.csv", "table.csv", "summary.md", "config.json",
                 "ablation_paper-map_total_steps.png"):
        assert (out / name).exists(), name
    records = pd.read_csv(out / "ablation.csv")
    assert CSV_COLUMNS <= set(records.columns)
    assert len(records) == 2 * 3 * 5  # seeds × tests × (variants + one no-learning control + references)
    table = pd.read_csv(out / "table.csv")
    assert set(table["variant"]) == {"paper", "next-hop+decay+shield", "next-hop+decay+shield:no-learning",
                                     "hungarian-bfs",
                                     "hungarian-pp"}
    base = table.set_index("variant")
    ratio = base["steps_vs_hungarian-bfs"]
    means = base["total_steps_mean"]
    assert ratio["hungarian-pp"] == pytest.approx(
        records[records.variant == "hungarian-pp"].total_steps.mean()
        / records[records.variant == "hungarian-bfs"].total_steps.mean())  # a ratio of the paired means
    assert means.notna().all()
    assert (base["n_seeds"] == 2).all()
    summary = (out / "summary.md").read_text()
    assert "next-hop+decay+shield" in summary and "steps ÷ hungarian-bfs" in summary
    # the shielded variant and the planner never collide
    safe = records[records["variant"].isin(["next-hop+decay+shield", "hungarian-pp"])]
    assert (safe["collisions"] == 0).all()


def test_the_lower_bound_is_below_every_row_and_its_ratio_is_paired(tiny_study):
    report, out = tiny_study
    records, base = report.records, report.table().set_index("variant")
    assert (base["makespan_vs_lower-bound"] >= 1).all()  # failed episodes count the cap
    planners = base.loc[["hungarian-bfs", "hungarian-pp"]]
    assert (planners["steps_vs_lower-bound"] >= 1).all()
    # waits count in the sum of costs: it is never below the moves
    assert (planners["decisions_vs_lower-bound"] >= planners["steps_vs_lower-bound"]).all()
    pp = records[records.variant == "hungarian-pp"]
    assert base.at["hungarian-pp", "steps_vs_lower-bound"] == pytest.approx(
        pp.total_steps.mean() / pp.steps_bound.mean())
    assert "sum of costs ÷ lower-bound" in (out / "summary.md").read_text()


def test_every_variant_sees_the_same_scenarios(tiny_study):
    report, _ = tiny_study
    training = report.training
    assert len(training) == 2 * 2  # one training run per seed and distinct training key
    # same scenarios: deterministic references give identical results within a seed
    rec = report.records
    pp = rec[rec["variant"] == "hungarian-pp"].groupby("seed")["total_steps"].apply(list)
    again = run_study(StudyConfig(variants=("paper",), seeds=2, episodes=5, tests=3,
                                  references=("hungarian-pp",))).records
    pp2 = again[again["variant"] == "hungarian-pp"].groupby("seed")["total_steps"].apply(list)
    assert pp.to_dict() == pp2.to_dict()


def test_unknown_variant_is_a_one_line_cli_error(tmp_path, capsys):
    code = main(["ablate", "--variants", "paper,bogus", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "bogus" in err and "valid:" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(KeyError, match="paper"):
        variant("bogus")


def test_cli_ablate_runs(tmp_path):
    out = tmp_path / "cli"
    assert main(["ablate", "--seeds", "1", "--episodes", "10", "--tests", "2",
                 "--variants", "tie=first", "--out", str(out)]) == 0
    assert (out / "ablation.csv").exists() and (out / "summary.md").exists()


def test_scaled_settings_grow_with_the_side():
    s = scaled_setting(40)
    assert (s.n_walls, s.n_agents, s.n_tasks, s.max_steps) == (12, 12, 24, 800)
    scenario = s.sample(np.random.default_rng(0))
    assert len(scenario.map) == 40 and scenario.agents.shape == (12, 2)
    assert scaled_setting(10).max_steps == 200


def _env():
    grid = GridMap(PAPER_MAP)
    s = sample_scenario(grid, 3, 6, np.random.default_rng(1))
    env = FleetEnv(grid.topology)
    env.reset(grid.nodes(s.agents), grid.nodes(s.tasks))
    return env


def test_no_stay_and_loop_breaker_change_only_the_action_choice():
    env = _env()
    q = np.zeros((3, 144, 5))
    q[:, :, STAY] = 1.0  # a table that always wants to stay
    rng = np.random.default_rng(0)
    assert (LearnedPolicy(q, QConfig()).act(env, rng) == STAY).all()
    assert (LearnedPolicy(q, QConfig(), no_stay=True).act(env, rng) != STAY).all()
    looping = LearnedPolicy(q, QConfig(), loop_breaker=2)
    first = looping.act(env, rng)
    assert (first == STAY).all()  # nothing visited yet
    assert (looping.act(env, rng) != STAY).all()  # staying again would revisit


def test_variant_strategy_is_shielded_when_asked():
    q = np.zeros((3, 144, 5))
    assert isinstance(make_variant_strategy(VARIANTS["shield"], q, QConfig()), Shielded)
    plain = make_variant_strategy(VARIANTS["reassign=every-step"], q, QConfig())
    assert plain.make_env(_env().topology, 50).reassign == "every-step"


def _follow_the_sign() -> np.ndarray:
    """A Q-table that always moves in the direction its state's sign names."""
    from pgmarl_sumo.core.topology import DIRECTION_VECTORS

    q = np.zeros((1, 144, 5))
    for s in range(144):
        sx, sy = divmod(s // 16, 3)
        hits = np.flatnonzero((DIRECTION_VECTORS == (sx - 1, sy - 1)).all(axis=1))
        q[0, s, hits[0] if hits.size else STAY] = 1.0
    return q


def _head_on(policy, seed: int) -> FleetEnv:
    """Two agents sent through a corridor with one bay in opposite directions (targets fixed)."""
    grid = GridMap(("......", "##.###"))
    env = FleetEnv(grid.topology)
    env.reset(grid.nodes([(0, 1), (0, 4)]), grid.nodes([(0, 5), (0, 0)]))
    env.targets = np.array([0, 1])
    rng = np.random.default_rng(seed)
    while not env.finished and not env.truncated:
        env.step(policy.act(env, rng))
    return env


@pytest.mark.parametrize("seed", range(4))
def test_back_off_resolves_a_head_on_stand_off_without_messages(seed):
    cfg = QConfig(state_kind="next-hop-sign", sensing="static+teammates")
    stuck = _head_on(LearnedPolicy(_follow_the_sign(), cfg), seed)
    assert not stuck.finished and stuck.agent_collisions > 100
    done = _head_on(LearnedPolicy(_follow_the_sign(), cfg, back_off=True), seed)
    assert done.finished and done.agent_collisions == 0 and done.static_collisions == 0


def test_wary_back_off_holds_back_from_a_cell_another_agent_can_enter():
    from pgmarl_sumo.grid.episode import run_episode

    grid = GridMap(("...", "...", "..."))
    agents, tasks = grid.nodes([(1, 0), (0, 1)]), grid.nodes([(1, 2), (2, 1)])
    cfg = QConfig(state_kind="next-hop-sign", sensing="static+teammates")
    q = _follow_the_sign()
    env = FleetEnv(grid.topology)
    env.reset(agents, tasks)  # both next hops are the centre cell
    rng = np.random.default_rng(0)
    bold = env.step(LearnedPolicy(q, cfg, back_off=True).act(env, rng))
    assert bold.agent_blocked.all(), "both step into the centre and block each other"
    env.reset(agents, tasks)
    wary = env.step(LearnedPolicy(q, cfg, back_off=True, wary=True).act(env, rng))
    centre = grid.nodes([(1, 1)])[0]
    assert not wary.agent_blocked.any() and centre not in env.pos, "neither takes the contested centre"
    for seed in range(4):
        rec = run_episode(LearnedPolicy(q, cfg, back_off=True, wary=True), grid.topology, agents, tasks,
                          np.random.default_rng(seed))
        assert rec.success


def test_every_next_hop_variant_runs_beside_its_no_learning_control():
    from pgmarl_sumo.core.registry import NO_LEARNING_SUFFIX as CONTROL_SUFFIX
    from pgmarl_sumo.runs.ablation import StudyConfig, run_study

    cfg = StudyConfig(variants=("paper", "next-hop+teammates+decay+back-off"), references=("hungarian-bfs",),
                      seeds=1, episodes=60, tests=4)
    rows = set(run_study(cfg).records.variant)
    assert f"next-hop+teammates+decay+back-off{CONTROL_SUFFIX}" in rows
    assert f"paper{CONTROL_SUFFIX}" not in rows  # the paper's target-sign state has no next hop to follow
