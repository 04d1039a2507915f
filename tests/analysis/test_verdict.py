"""The verdict a run's report opens with: the best against each reference, failures counted at the
horizon, intervals that say what they are, and the page that shows it first."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pgmarl_sumo.analysis.html import write_report
from pgmarl_sumo.analysis.verdict import verdict

HORIZON = 1800.0


def _episodes(makespans: dict[str, list[float]], errors: dict[str, list[str]] | None = None) -> pd.DataFrame:
    """Episodes records; a makespan at the horizon is a failed episode (tasks left)."""
    rows = []
    for name, values in makespans.items():
        for e, m in enumerate(values):
            failed = m >= HORIZON
            rows.append({"strategy": name, "episode": e, "success": not failed, "makespan_s": m,
                         "tasks_done": 5 if failed else 6, "n_tasks": 6, "fleet_lost": int(failed),
                         "background_time_loss_s": 100.0 * (e + 1),
                         "error": (errors or {}).get(name, [""] * len(values))[e]})
    return pd.DataFrame(rows)


REF = [300.0, 320, 340, 360, 380, 400]


def test_the_fastest_row_beats_the_reference_only_with_its_interval_below_one() -> None:
    v = verdict(_episodes({"hungarian-bfs-replan": REF, "pgmarl": [m * 0.8 for m in REF],
                           "nexthop": [m * 0.8 for m in REF], "greedy": [m * 0.95 + 30 for m in REF]}),
                horizon_s=HORIZON)
    first = v.against[0]
    assert first.reference == "hungarian-bfs-replan" and first.best == ("pgmarl", "nexthop")  # a tie
    assert first.ratio == pytest.approx(0.8) and first.beats
    sentence = v.sentences()[0]
    assert "`pgmarl` and `nexthop` tie as best, makespan ×0.800" in sentence and "20% shorter" in sentence
    assert "beats it" in sentence and "[no spread]" in sentence  # 0.8 on every pair: no zero-width interval
    assert v.against[1].reference == "nexthop" and not v.against[1].beats  # pgmarl drove as nexthop did
    row = v.table.set_index("strategy").loc["greedy"]
    assert row["failed"] == "0/6" and row["tasks done"] == "36/36"
    assert row["makespan median (s)"] == f"{np.median([m * 0.95 + 30 for m in REF]):.0f}"


def test_a_row_that_fails_its_hardest_episodes_is_never_crowned() -> None:
    # Fast where it finishes, but two episodes left at the horizon: counted there, not censored.
    quitter = [200.0, 210, 220, 230, HORIZON, HORIZON]
    v = verdict(_episodes({"hungarian-bfs-replan": REF, "pgmarl": quitter}), horizon_s=HORIZON)
    a = v.against[0]
    assert a.best == ("pgmarl",) and not a.beats
    censored = np.exp(np.mean(np.log(np.array(quitter[:4]) / REF[:4])))
    assert censored < 1 < a.ratio  # the both-finished ratio would flatter it
    assert "Failed episodes: `pgmarl` 2/6" in v.sentences()[0]
    assert "no strategy was faster" in v.sentences()[0]


def test_lower_success_is_no_win_even_with_a_shorter_makespan() -> None:
    ref = [300.0 + 5 * i for i in range(20)]
    fast_but_failing = [m * 0.5 for m in ref[:19]] + [HORIZON]
    a = verdict(_episodes({"hungarian-bfs-replan": ref, "greedy": fast_but_failing}),
                horizon_s=HORIZON).against[0]
    assert a.high < 1 and a.success_lower and not a.beats
    assert a.outcome() == "not shown to beat it: its success rate is lower"


def test_too_few_episodes_give_no_interval_and_no_verdict() -> None:
    v = verdict(_episodes({"hungarian-bfs-replan": REF[:2], "pgmarl": [250.0, 330]}), horizon_s=HORIZON)
    assert "[too few]" in v.sentences()[0] and "too few paired episodes (2)" in v.sentences()[0]
    table = v.table.set_index("strategy")
    assert table.at["pgmarl", "success [95% CI]"] == "100% [too few]"
    assert table.at["pgmarl", "makespan ÷ hungarian-bfs-replan [95% CI]"].endswith("[too few]")


def test_crashed_episodes_count_in_no_figure_and_are_listed() -> None:
    errors = {"pgmarl": ["", "", "", "", "", "libsumo crashed"]}
    v = verdict(_episodes({"hungarian-bfs-replan": REF, "pgmarl": [m * 0.9 for m in REF]}, errors),
                horizon_s=HORIZON)
    assert v.failed["pgmarl"] == (0, 5, 1)
    assert "`pgmarl` 0/5 (+1 crashed)" in v.failures()
    assert v.table.set_index("strategy").at["pgmarl", "n"] == 5
    assert "counts at the horizon, 1800 s" in v.rule()


def test_a_run_without_a_reference_says_so() -> None:
    v = verdict(_episodes({"greedy": REF, "hungarian-bfs": REF}), horizon_s=HORIZON)
    assert v.against == () and v.headline()[0].startswith("no reference strategy")
    assert list(v.table.columns[:5]) == ["strategy", "n", "success [95% CI]", "failed", "makespan median (s)"]



def test_a_run_whose_tasks_arrive_is_judged_by_completion_time() -> None:
    # Equal makespans (the last release holds them), pgmarl's tasks done sooner after release.
    records = _episodes({"hungarian-bfs-replan": REF, "pgmarl": REF})
    records["completion_mean_s"] = np.where(records.strategy == "pgmarl", 60.0, 100.0) + records.episode
    by_makespan = verdict(records, horizon_s=HORIZON)
    by_completion = verdict(records, horizon_s=HORIZON, metric="completion_mean_s")
    assert by_makespan.against[0].ratio == pytest.approx(1.0) and not by_makespan.against[0].beats
    a = by_completion.against[0]
    assert a.best == ("pgmarl",) and a.ratio < 0.7 and a.beats
    assert "best, mean completion ×" in by_completion.sentences()[0]
    assert "mean completion median (s)" in by_completion.table.columns
    assert "in every mean completion figure" in by_completion.rule()

def test_the_report_opens_with_the_verdict_and_folds_the_rest(tmp_path) -> None:
    v = verdict(_episodes({"hungarian-bfs-replan": REF, "pgmarl": [m * 0.8 for m in REF]}), horizon_s=HORIZON)
    (tmp_path / "summary.md").write_text(f"# Run\n\nOne line.\n\n## Verdict\n\n{v.markdown()}\n\n"
                                         "## Every strategy\n\n| a | b |\n| --- | --- |\n| 1 | 2 |\n")
    page = write_report(tmp_path).read_text()
    verdict_at = page.index('<section class="verdict">')
    details_at = page.index("<details><summary>All tables")
    assert page.index("<h2>Run</h2>") < verdict_at < details_at
    assert page.index("Every strategy") > details_at  # the full tables follow, collapsed
    assert page[verdict_at:details_at].count("<table>") == 1


@pytest.mark.parametrize(("arrivals", "measure"), [("none", "makespan"), ("poisson:30", "mean completion")])
def test_a_runs_report_leads_with_the_measure_its_tasks_call_for(arrivals, measure) -> None:
    from pgmarl_sumo import RunConfig
    from pgmarl_sumo.runs.sumo_run import SumoReport

    records = _episodes({"hungarian-bfs-replan": REF, "pgmarl": REF})
    records["completion_mean_s"] = np.where(records.strategy == "pgmarl", 60.0, 100.0) + records.episode
    empty = pd.DataFrame()
    cfg = RunConfig(scenario="district10", episodes=6, arrivals=arrivals)
    report = SumoReport(cfg, records, empty, empty, pd.DataFrame(columns=["target"]), {}, empty, empty, empty)
    v = report.verdict()
    assert v.measure == measure and v.against[0].beats == (measure == "mean completion")
    assert (report.box_metrics()[0] == "completion_mean_s") == (measure == "mean completion")
    assert "makespan_s" in report.box_metrics()  # the makespan stays beside it
