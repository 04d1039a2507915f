"""Bad input: one line naming the scenario and field, exit 2, no output folder."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.rerouters import load_closures
from pgmarl_sumo.sumo_nets import scenario_path

GOOD = {"map": ["....", ".#..", "...."], "agents": [[0, 0]], "tasks": [[2, 3]]}


def with_change(**change):
    item = dict(GOOD)
    item.update(change)
    return {"scenarios": [GOOD, item]}


CASES = [
    (with_change(map=["...", ".."]), "scenario 1: map"),
    (with_change(map=["..x."]), "scenario 1: map"),
    (with_change(agents=[[1, 1]]), "scenario 1: agents[0]"),
    (with_change(tasks=[[5, 0]]), "scenario 1: tasks[0]"),
    (with_change(tasks=[[0, 0]]), "scenario 1: tasks[0]"),
    (with_change(map=["..#.", "..#.", "..#."], tasks=[[0, 3]]), "scenario 1: tasks[0]"),
    (with_change(agents="north"), "scenario 1: agents"),
    ({"scenarios": []}, "'scenarios'"),
]


@pytest.mark.parametrize(("data", "needle"), CASES)
def test_bad_scenario_file_is_one_line_exit_2_and_no_output(tmp_path, capsys, data, needle):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    out = tmp_path / "out"
    code = main(["paper", "--episodes", "5", "--scenarios", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err and str(path) in err
    assert "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == [path]


def test_missing_and_malformed_files(tmp_path, capsys):
    assert main(["paper", "--scenarios", str(tmp_path / "nope.json"), "--quiet"]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["paper", "--scenarios", str(bad), "--quiet"]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_paper_command_writes_the_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["paper", "--episodes", "20", "--tests", "2", "--out", str(out), "--quiet"]) == 0
    assert (out / "eval.csv").exists() and (out / "summary.md").exists()


@pytest.mark.parametrize(("args", "needle"), [
    (["--close", "NOPE@1:2"], "--close: unknown edge or lane 'NOPE'"),
    (["--close", "E4F4@9:3"], "must exceed begin_s"),
    (["--strategies", "pgmarl,teleport"], "--strategies: unknown 'teleport'"),
    (["--fleet", "0"], "at least 1"),
    (["nowhere.sumocfg"], "nowhere.sumocfg: scenario file not found"),
])
def test_run_rejects_bad_input_before_simulating(tmp_path, capsys, args, needle):
    out = tmp_path / "out"
    assert main(["run", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_run_rejects_a_tasks_file_naming_an_unknown_edge(tmp_path, capsys):
    tasks = tmp_path / "tasks.csv"
    tasks.write_text("task_id,edge,pos,service_s\nt0,A0B0,10,5\nt1,ZZ,3,5\n")
    assert main(["run", "--tasks-file", str(tasks), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert f"{tasks}: line 3: edge: 'ZZ'" in capsys.readouterr().err


def test_train_writes_a_loadable_policy(tmp_path):
    from pgmarl_sumo.core.policy_file import load_policy

    path = tmp_path / "p.npz"
    assert main(["train", "--grid", "--episodes", "30", "--out", str(path), "--quiet"]) == 0
    policy, meta = load_policy(path)
    assert policy.q.shape == (3, 144, 5) and meta["trained_on"] == "grid"
    assert policy.cfg.state_kind == "next-hop-sign"


def _bad_policy(tmp_path, kind: str):
    path = tmp_path / f"{kind}.npz"
    meta = json.dumps({"format_version": 1, "q": {}, "rewards": {}})
    if kind == "nan":
        np.savez(path, q=np.full((1, 144, 5), np.nan), meta=np.array(meta))
    elif kind == "no-agents":
        np.savez(path, q=np.zeros((0, 144, 5)), meta=np.array(meta))
    elif kind == "meta-list":
        np.savez(path, q=np.zeros((1, 144, 5)), meta=np.array("[1, 2]"))
    else:
        np.savez(path, q=np.zeros((3, 144, 5)), meta=np.array(meta))
        path.write_bytes(path.read_bytes()[:2000])
    return path


def _scenario_file(tmp_path, text: str):
    path = tmp_path / "s.json"
    path.write_text(text)
    return path


# Each of these once ended in a traceback, or ran on garbage; now: one line, exit 2, nothing written.
REFUSED = [
    (["run", "--seed", "-1"], "--seed: must be at least 0"),
    (["train", "--seed", "-1"], "--seed: must be at least 0"),
    (["paper", "--seed", "-1"], "--seed: must be at least 0"),
    (["run", "--strategies", ","], "--strategies: name at least one"),
    (["run", "--strategies", "greedy,greedy"], "--strategies: names 'greedy' twice"),
    (["run", "--train-episodes", "0"], "--train-episodes: must be at least 1"),
    (["train", "--episodes", "0"], "--episodes: must be at least 1"),
    (["train", "--tasks", "0"], "--tasks: must be at least 1"),
    (["train", "--fleet", "200"], "cannot hold 200 agents"),
    (["paper", "--tests", "0"], "--tests: must be at least 1"),
    (["ablate", "--seeds", "0"], "--seeds: must be at least 1"),
    (["ablate", "--tests", "0"], "--tests: must be at least 1"),
    (["ablate", "--episodes", "0"], "--episodes: must be at least 1"),
    (["ablate", "--variants", "nope"], "--variants: unknown 'nope'"),
    (["run", "--service", "-10"], "--service: must be at least 0"),
    (["run", "--service", "nan"], "--service: must be a finite number"),
    (["run", "--horizon", "-5"], "--horizon: must be greater than 0"),
    (["run", "--horizon", "nan"], "--horizon: must be a finite number"),
    (["run", "--horizon", "inf"], "--horizon: must be a finite number"),
    (["paper", "--alpha-end", "nan"], "--alpha-end: must be a finite number"),
    (["train", "--alpha-end", "2"], "--alpha-end: must be at most 1"),
    (["paper", "--gamma", "1.5"], "--gamma: must be at most 1"),
    (["paper", "--eta", "inf"], "--eta: must be a finite number"),
    (["run", "--fleet", "1.5"], "invalid int value: '1.5'"),
    (["run", "--workers", "-1"], "--workers: must be at least 0"),
    (["run", "--retries", "-1"], "--retries: must be at least 0"),
    (["paper", "--strategies", "greedy,teleport"], "--strategies: unknown 'teleport'"),
    (["run", "--close", "-219816216#0@30:900"], "--close: unknown edge or lane '-219816216#0'"),
    (["run", "--close=-219816216#0@30:900"], "--close: unknown edge or lane '-219816216#0'"),
    (["run", "--sumo-args=--mesosim"], "--sumo-args: mesosim: "),
    (["run", "--arrivals", "poisson:0"], "--arrivals: must be none or poisson:RATE_PER_HOUR"),
    (["run", "--hotspots", "3"], "--hotspots: places requests that arrive: give arrivals too"),
    (["run", "--arrivals", "poisson:60", "--hotspots", "0"], "--hotspots: must be none, K or K:RADIUS_M"),
]


@pytest.mark.parametrize(("args", "needle"), REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_refused_in_one_line_before_compute(tmp_path, capsys, args, needle):
    out = tmp_path / ("p.npz" if args[0] == "train" else "out")
    assert main([*args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("kind", "needle"), [
    ("nan", "NaN or infinite"), ("no-agents", "with 1 to"), ("meta-list", "meta: must be a JSON object"),
    ("truncated", "not a pgmarl-sumo policy file"),
])
def test_bad_policy_files_are_refused_before_any_episode(tmp_path, capsys, kind, needle):
    policy = _bad_policy(tmp_path, kind)
    out = tmp_path / "out"
    assert main(["run", "--policy", str(policy), "--strategies", "pgmarl", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(("text", "needle"), [
    ('{"scenarios": [{"map": ["...."], "agents": [[0, 0.5]], "tasks": [[0, 3]]}]}', "agents: must be"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, true]], "tasks": [[0, 3]]}]}', "agents: must be"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, 1e400]], "tasks": [[0, 3]]}]}', "agents: must be"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, Infinity]], "tasks": [[0, 3]]}]}', "not valid JSON"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, NaN]], "tasks": [[0, 3]]}]}', "not valid JSON"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, ' + "9" * 5000 + ']], "tasks": [[0, 3]]}]}',
     "not valid JSON"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, ' + "9" * 40 + ']], "tasks": [[0, 3]]}]}',
     "agents: must be"),
    ("[" * 100_000 + "]" * 100_000, "not valid JSON"),
    ('{"scenarios": ' + "[" * 30 + "]" * 30 + "}", "nested deeper"),
    (json.dumps({"scenarios": [{"map": ["." * 300], "agents": [[0, 0]], "tasks": [[0, 1]]}]}), "sides over"),
    ('{"scenarios": [{"map": ["...."], "agents": [[0, 1]], "tasks": [[0, 1]]}]}',
     "tasks[0]: cell (0, 1) duplicates agents[0]"),
    ('{"scenarios": [{"map": [".#.."], "agents": [[0, 0]], "tasks": [[0, 3]]}]}',
     "tasks[0]: cell (0, 3) is unreachable"),
])
def test_hostile_scenario_json(tmp_path, capsys, text, needle):
    path = _scenario_file(tmp_path, text)
    assert main(["paper", "--scenarios", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_tasks_file_with_nan_service_is_refused(tmp_path, capsys):
    tasks = tmp_path / "tasks.csv"
    tasks.write_text("task_id,edge,pos,service_s\nt0,A0B0,10,nan\n")
    assert main(["run", "--tasks-file", str(tasks), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert f"{tasks}: line 2: service_s: must be a finite number" in capsys.readouterr().err


def test_every_option_default_is_the_config_default():
    from pgmarl_sumo.cli.main import build_parser
    from pgmarl_sumo.cli.options import values
    from pgmarl_sumo.cli.paper import PAPER
    from pgmarl_sumo.cli.run import RUN
    from pgmarl_sumo.cli.train import TRAIN
    from pgmarl_sumo.runs.paper import PaperConfig
    from pgmarl_sumo.sumo.config import RunConfig

    parser = build_parser()
    run = values(RunConfig, parser.parse_args(["run"]), RUN)
    assert RunConfig(**run) == RunConfig()
    assert PaperConfig(**values(PaperConfig, parser.parse_args(["paper"]), PAPER)) == PaperConfig()
    train = values(RunConfig, parser.parse_args(["train"]), TRAIN)
    assert train["q"] == RunConfig().q and train["fleet"] == 3


def test_learning_options_reach_the_config(tmp_path):
    from pgmarl_sumo.cli.common import synced
    from pgmarl_sumo.cli.main import build_parser
    from pgmarl_sumo.cli.options import values
    from pgmarl_sumo.cli.paper import PAPER
    from pgmarl_sumo.runs.paper import PaperConfig

    args = build_parser().parse_args(["paper", "--eta", "0.5", "--gamma", "0.9", "--max-steps", "50",
                                      "--reward-collision", "-3", "--alpha", "0.2"])
    cfg = PaperConfig(**values(PaperConfig, synced(args, steps="max_steps"),
                               [*PAPER, "q.max_steps", "rewards.gamma"]))
    assert (cfg.rewards.eta, cfg.rewards.gamma, cfg.q.gamma, cfg.rewards.collision) == (0.5, 0.9, 0.9, -3)
    assert (cfg.max_steps, cfg.q.max_steps, cfg.q.alpha) == (50, 50, 0.2)


def test_help_shows_defaults_strategy_names_and_version(capsys, monkeypatch):
    from pgmarl_sumo.cli.main import build_parser
    from pgmarl_sumo.core.registry import strategy_names

    monkeypatch.setenv("COLUMNS", "400")
    help_text = build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    names = f"Names: {', '.join(strategy_names('sumo'))}"
    assert "".join(names.split()) in "".join(help_text.split())  # however argparse wraps the list
    assert "(default: 5)" in help_text and "--eta" in help_text and "--close=" in help_text
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("pgmarl-sumo ")
    ablate = build_parser()._subparsers._group_actions[0].choices["ablate"].format_help()
    assert "--seed" in ablate and "--quiet" in ablate


@pytest.mark.parametrize("scenario", [[], ["district10"]])
def test_run_and_run_district10_use_the_same_default_closures(tmp_path, monkeypatch, scenario):
    import pgmarl_sumo.runs.sumo_run as run_module
    from pgmarl_sumo.sumo_nets import scenario_path

    seen = {}

    def fake(cfg, **kw):
        seen["closures"] = cfg.closures
        raise InputError("stop")

    monkeypatch.setattr(run_module, "run_scenario", fake)
    assert main(["run", *scenario, "--quiet", "--out", str(tmp_path / "out")]) == 2
    assert [c.target for c in seen["closures"]] == [
        c.target for c in load_closures(scenario_path().parent / "closures.csv")]
    assert seen["closures"]


@pytest.mark.parametrize(("options", "targets"), [
    (["--closures", "none"], []), (["--closures", "none", "--close", "E4F4@30:60"], ["E4F4"]),
    (["--close", "E4F4@30:60", "--close", "D5D6_0@0:"], ["E4F4", "D5D6_0"])])
def test_given_closures_replace_the_scenarios_own(tmp_path, monkeypatch, options, targets):
    import pgmarl_sumo.runs.sumo_run as run_module

    seen = {}

    def fake(cfg, **kw):
        seen["closures"] = cfg.closures
        raise InputError("stop")

    monkeypatch.setattr(run_module, "run_scenario", fake)
    assert main(["run", *options, "--quiet", "--out", str(tmp_path / "out")]) == 2
    assert [c.target for c in seen["closures"]] == targets


@pytest.mark.parametrize(("options", "out"), [
    ([], Path("runs/district10")), (["irregular"], Path("runs/irregular")),
    (["--out", "mine"], Path("mine")), (["--close", "street:E4F4@30:60"], Path("runs/district10"))])
def test_out_is_named_after_the_scenario(tmp_path, monkeypatch, options, out):
    import pgmarl_sumo.runs.sumo_run as run_module

    seen = {}

    def fake(cfg, work, **kw):
        seen["out"], seen["closures"] = work.parent / work.name.removesuffix(".partial"), cfg.closures
        raise InputError("stop")

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(run_module, "run_scenario", fake)
    assert main(["run", *options, "--quiet"]) == 2
    assert seen["out"] == out
    if "--close" in options:  # a street is both its directions
        assert [c.target for c in seen["closures"]] == ["E4F4", "F4E4"]


def test_an_unknown_street_is_one_line_before_any_compute(tmp_path, capsys):
    assert main(["run", "--close", "street:High Street@30:60", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pgmarl-sumo: error: --close: street 'High Street': no street of that name")
    assert len(err.splitlines()) == 1 and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_closure_outside_the_simulated_time_is_a_warning_and_never_applied(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--close", "B2C2@5000:6000", "--horizon", "120", "--episodes", "1",
                 "--strategies", "hungarian-bfs", "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert ("pgmarl-sumo: warning: --close: closure of 'B2C2' at 5000–6000 s is outside the simulated time "
            "0–120 s: never applied") in err
    summary = (out / "summary.md").read_text()
    assert "1 runtime closure(s), 1 of them outside the simulated time 0–120 s and never applied" in summary
    assert pd.read_csv(out / "episodes.csv").closures_applied.tolist() == [0]


def test_configs_validate_in_python_too():
    from pgmarl_sumo.core.qtable import QConfig
    from pgmarl_sumo.sumo.config import RunConfig

    cfg = RunConfig(scenario="irregular", strategies="greedy")
    assert cfg.scenario == scenario_path("irregular") and cfg.strategies == ("greedy",)
    assert cfg.closures == tuple(load_closures(scenario_path("irregular").parent / "closures.csv"))
    for bad in ({"fleet": 2.5}, {"fleet": True}, {"seed": -1}, {"horizon_s": math.inf},
                {"scenario": "district1"}, {"arrivals": "poisson:60", "tasks_file": Path("t.csv")}):
        with pytest.raises(InputError):
            RunConfig(**{"scenario": "district10", **bad})
    with pytest.raises(InputError, match="RunConfig.scenario: district1: scenario file not found"):
        RunConfig(scenario="district1")
    with pytest.raises(ValueError, match="alpha_end"):
        QConfig(alpha_end=math.nan)
    from pgmarl_sumo.runs.paper import PaperConfig

    with pytest.raises(InputError, match="PaperConfig.map: sides over 256"):
        PaperConfig(map=("." * 1500,) * 2)


@pytest.mark.parametrize("option", ["--closures", "--tasks-file"])
def test_oversized_closure_and_tasks_files_are_refused(tmp_path, capsys, option):
    path = tmp_path / "big.csv"
    path.write_text("target,begin_s,end_s\n" + "E4F4,1,2\n" * 300_000)
    assert main(["run", option, str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "MiB limit" in capsys.readouterr().err


def test_a_scenario_whose_rerouters_close_every_edge_is_refused(tmp_path, capsys):
    import sumolib

    from pgmarl_sumo.sumo_nets import scenario_path

    src = scenario_path().parent
    edges = [e.getID() for e in sumolib.net.readNet(str(src / "district10.net.xml")).getEdges()]
    closing = "".join(f'<closingReroute id="{e}"/>' for e in edges)
    (tmp_path / "all.xml").write_text(
        f'<additional><rerouter id="all" edges="{edges[0]}"><interval begin="0" end="86400">{closing}'
        '</interval></rerouter></additional>')
    cfg = tmp_path / "closed.sumocfg"
    cfg.write_text(f'<configuration><input><net-file value="{src / "district10.net.xml"}"/>'
                   f'<additional-files value="all.xml"/></input></configuration>')
    assert main(["run", str(cfg), "--strategies", "greedy", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'all.xml'}: every edge the fleet can use is closed at the start" in err
    assert len(err.strip().splitlines()) == 1


def test_exit_1_when_every_episode_failed(tmp_path, monkeypatch, capsys):
    import pgmarl_sumo.runs.sumo_run as run_module

    class Failed:
        episodes = pd.DataFrame({"strategy": ["greedy", "greedy", "nexthop"], "error": ["x", "y", ""]})
        errors = ["greedy episode 0: x", "greedy episode 1: y"]

        def save(self, out, overwrite):
            Path(out).mkdir()

        def verdict(self):
            from pgmarl_sumo.analysis.verdict import verdict

            records = self.episodes.assign(episode=[0, 1, 0], success=False, makespan_s=1.0, tasks_done=0,
                                           n_tasks=1, fleet_lost=0, background_time_loss_s=0.0)
            return verdict(records, horizon_s=1.0)

    monkeypatch.setattr(run_module, "run_scenario", lambda cfg, **kw: Failed())
    assert main(["run", "--strategies", "greedy", "--out", str(tmp_path / "out"), "--quiet"]) == 1
    out, err = capsys.readouterr()
    assert err.strip().splitlines()[-1] == "pgmarl-sumo: every episode of greedy failed"
    assert out.splitlines() == [  # the three-line headline
        "against nexthop: no other strategy ran on the same episodes",
        "Failed episodes: greedy 0/0 (+2 crashed), nexthop 1/1.",
        f"report: {tmp_path / 'out' / 'report.html'}"]


def test_paper_variant_trains_and_runs_the_ablation_variant():
    from pgmarl_sumo.core.qtable import QConfig
    from pgmarl_sumo.runs.paper import PaperConfig, run_paper

    def pgmarl_rows(variant):
        cfg = PaperConfig(tests=4, seed=2, q=QConfig(episodes=60), variant=variant,
                          strategies=("pgmarl", "pgmarl+shield"))
        ev = run_paper(cfg, progress=False).eval.drop(columns=["exec_s"])
        return cfg, ev[ev.strategy == "pgmarl"].drop(columns="strategy").reset_index(drop=True), \
            ev[ev.strategy == "pgmarl+shield"].drop(columns="strategy").reset_index(drop=True)

    cfg, plain, shielded = pgmarl_rows("next-hop+decay+shield")
    assert (cfg.q.state_kind, cfg.q.alpha_end) == ("next-hop-sign", 0.01)
    pd.testing.assert_frame_equal(plain, shielded)  # the variant's own shield, not applied twice
    _, plain, shielded = pgmarl_rows(None)
    assert not plain.equals(shielded)
