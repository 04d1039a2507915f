"""Q-learning in SUMO itself: every rollout transition updates the table; a seed gives one table."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.jobkeys import JobFailed
from pgmarl_sumo.core.policy_file import load_policy
from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.runs.sumo_training import train_in_sumo
from pgmarl_sumo.sumo.config import SUMO_TRAINING, RunConfig
from pgmarl_sumo.sumo.env import SumoFleetEnv
from pgmarl_sumo.sumo.learn import learn, rollout
from pgmarl_sumo.sumo_nets import scenario_path

SMALL = RunConfig(scenario=scenario_path("district10"), fleet=3, tasks=4, horizon_s=400.0,
                  q=replace(SUMO_TRAINING, episodes=4))


def test_every_transition_updates_its_entry():
    env = SumoFleetEnv(SMALL)
    tables = np.arange(SMALL.fleet)
    tr = rollout(env, np.zeros((3, 144, 5)), tables, eps=1.0, seed=0)
    env.close()
    assert tr.agents.size > 10 and tr.terminal.any()
    q = np.zeros((3, 144, 5))
    learn(q, tables, tr, alpha=0.1, gamma=0.95)
    keys = list(zip(tr.agents.tolist(), tr.states.tolist(), tr.actions.tolist(), strict=True))
    changed = set(zip(*(a.tolist() for a in np.nonzero(q)), strict=True))
    # no transition skipped, nothing else touched
    assert {k for k, r in zip(keys, tr.rewards, strict=True) if r != 0} <= changed <= set(keys)
    # an entry visited once by a terminal transition holds exactly α·r (no bootstrap)
    once = [i for i, k in enumerate(keys) if keys.count(k) == 1 and tr.terminal[i]]
    assert once
    for i in once:
        assert q[keys[i]] == pytest.approx(0.1 * tr.rewards[i])


def test_training_in_sumo_is_deterministic_and_the_cli_writes_a_policy(tmp_path, capsys):
    q1, log = train_in_sumo(SMALL, workers=1, progress=False)
    assert len(log) == 4 and (q1 != 0).sum() > 20
    out = tmp_path / "p.npz"
    assert main(["train", "district10", "--in-sumo", "--fleet", "3", "--tasks", "4", "--horizon", "400",
                 "--episodes", "4", "--workers", "2", "--out", str(out), "--quiet"]) == 0
    policy, meta = load_policy(out)
    assert "in SUMO" in meta["trained_on"] and QConfig(**meta["q"]) == SMALL.q
    np.testing.assert_array_equal(policy.q, q1)  # 1 worker or 2: the same table
    assert "4 SUMO episodes" in capsys.readouterr().out
    # the table drives the learned-yielding strategy of run
    runs = tmp_path / "runs"
    assert main(["run", "district10", "--strategies", "pgmarl-learned-yield,nexthop", "--policy", str(out),
                 "--episodes", "1", "--horizon", "600", "--workers", "1", "--out", str(runs), "--quiet"]) == 0
    episodes = pd.read_csv(runs / "episodes.csv")
    assert set(episodes.strategy) == {"pgmarl-learned-yield", "nexthop"} and (episodes.error.isna()).all()


def test_in_sumo_needs_a_scenario(tmp_path, capsys):
    assert main(["train", "--in-sumo", "--out", str(tmp_path / "p.npz")]) == 2
    assert "--in-sumo: name the SUMO scenario" in capsys.readouterr().err


def test_a_training_whose_every_rollout_fails_ends_with_the_error_instead_of_hanging(tmp_path):
    # each worker's env cannot load the scenario's network: every rollout of the first round fails
    broken = tmp_path / "broken.sumocfg"
    broken.write_text('<configuration><input><net-file value="missing.net.xml"/></input></configuration>')
    cfg = replace(SMALL, scenario=broken)
    with pytest.raises(JobFailed, match="every rollout of episodes 0-3 failed.*missing.net.xml"):
        train_in_sumo(cfg, workers=1, progress=False)


def test_a_run_trained_in_sumo_gives_each_learned_strategy_its_own_table(tmp_path):
    from pgmarl_sumo.runs.sumo_run import plan_jobs
    from pgmarl_sumo.sumo.config import prepare

    cfg = replace(SMALL, training="sumo", strategies=("pgmarl", "pgmarl-learned-yield", "nexthop"),
                  episodes=1, workers=1)
    plan = plan_jobs(prepare(cfg), tmp_path / "work")
    files = {j.strategy: j.policy_file for j in plan.jobs}
    assert files["nexthop"] is None and files["pgmarl"] != files["pgmarl-learned-yield"]
    sources = {s: load_policy(f)[1]["trained_on"] for s, f in files.items() if f}
    assert "the yielding rule" in sources["pgmarl"] and "learned yielding" in sources["pgmarl-learned-yield"]
    assert plan.train_s > 0
    # resumed, the same tables are found, not trained again
    again = plan_jobs(prepare(cfg), tmp_path / "work", resume=True)
    assert again.train_s == 0 and [j.policy_file for j in again.jobs] == [j.policy_file for j in plan.jobs]


@pytest.mark.slow
def test_a_rollout_worker_killed_once_costs_nothing_the_table_is_the_undisturbed_one():
    import os
    import signal
    import threading
    import time
    from pathlib import Path

    cfg = replace(SMALL, q=replace(SUMO_TRAINING, episodes=8))
    undisturbed, _ = train_in_sumo(cfg, workers=2, progress=False)
    out = {}

    def train() -> None:
        out["q"], out["log"] = train_in_sumo(cfg, workers=2, progress=False)

    def workers() -> list[int]:
        """The executor's workers among this process's children (of any thread)."""
        tasks = Path(f"/proc/{os.getpid()}/task").iterdir()
        kids = [k for t in tasks for k in (t / "children").read_text().split()]
        return [int(k) for k in kids if b"_child" in Path(f"/proc/{k}/cmdline").read_bytes()]

    thread = threading.Thread(target=train)
    thread.start()
    end = time.monotonic() + 120
    while not workers() and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(1.0)  # inside a rollout
    os.kill(workers()[0], signal.SIGKILL)
    thread.join(300)
    assert not thread.is_alive()
    np.testing.assert_array_equal(out["q"], undisturbed)
    assert out["log"].episode.tolist() == list(range(8))
    assert (out["log"].error == "").all()


def test_a_shaped_training_gets_its_own_policy_file_and_says_so(tmp_path):
    from pgmarl_sumo.runs.sumo_run import _policy_file

    cfg = replace(SMALL, training="sumo")
    plain = _policy_file(cfg, "pgmarl", tmp_path)
    assert _policy_file(replace(cfg, sumo_shaping="none"), "pgmarl", tmp_path) == plain  # the default
    names = {_policy_file(replace(cfg, sumo_shaping=f), "pgmarl", tmp_path) for f in ("paper", "ng")}
    assert len(names) == 2 and plain not in names
    out = tmp_path / "p.npz"
    assert main(["train", "district10", "--in-sumo", "--fleet", "3", "--tasks", "4", "--horizon", "300",
                 "--episodes", "1", "--workers", "1", "--sumo-shaping", "ng", "--out", str(out),
                 "--quiet"]) == 0
    assert load_policy(out)[1]["rewards"]["shaping"] == "ng"  # the shaping SUMO paid, not the grid's
