"""Tests of the analysis package on small synthetic records with hand-computed values."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection, PolyCollection
from matplotlib.figure import Figure
from scipy import stats as sps

from pgmarl_sumo import analysis
from pgmarl_sumo.analysis import (
    ablation_bars,
    as_bool,
    check_claims,
    closure_timeline,
    collisions_box,
    compute_time,
    describe,
    episode_boxes,
    metric_domain,
    network_map,
    paper_claims,
    ratio_to,
    routes_map,
    seed_level,
    steps_box,
    strategy_table,
    success_rate,
    table,
    training_collisions,
    training_curve,
    training_steps,
)
from pgmarl_sumo.analysis.labels import duration

N = 20


def make_eval(steps: dict[str, np.ndarray], collisions: dict[str, np.ndarray]) -> pd.DataFrame:
    frames = []
    for name, s in steps.items():
        c = np.asarray(collisions[name], dtype=float)
        frames.append(pd.DataFrame({
            "strategy": name,
            "iteration": np.arange(len(s)),
            "total_steps": np.asarray(s, dtype=float),
            "static_collisions": 0.0,
            "agent_collisions": c,
            "collisions": c,
            "makespan": np.asarray(s, dtype=float) / 3,
            "success": True,
            "exec_s": 0.001,
            "decisions": 30,
        }))
    return pd.concat(frames, ignore_index=True)


def make_timing(exec_s: dict[str, float], train_s: float = 30.0) -> pd.DataFrame:
    rows = [(s, "exec", t, 1000) for s, t in exec_s.items()]
    rows.append(("pgmarl", "train", train_s, 200_000))
    return pd.DataFrame(rows, columns=["strategy", "phase", "seconds", "decisions"])


def make_train_log(steps: np.ndarray, collisions: np.ndarray, seeds: int = 1) -> pd.DataFrame:
    episodes = np.arange(1, len(steps) + 1)
    return pd.concat([
        pd.DataFrame({
            "seed": seed,
            "episode": episodes,
            "epsilon": np.linspace(0.9, 0.05, len(steps)),
            "total_steps": steps + seed,
            "collisions": collisions,
            "makespan": steps / 3,
            "return": -steps,
        })
        for seed in range(seeds)
    ], ignore_index=True)


def spike(n: int, where: dict[int, float]) -> np.ndarray:
    x = np.zeros(n)
    for i, v in where.items():
        x[i] = v
    return x


@pytest.fixture
def agreeing() -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    i = np.arange(N)
    ev = make_eval(
        {
            "greedy": np.linspace(30, 60, N),
            "hungarian-bfs": 25 + i % 3,
            "pgmarl": 28 + i % 2,
            "cbs": np.full(N, 1.0),  # unknown strategy: must be ignored
        },
        {
            "greedy": 5 + i % 5,
            "hungarian-bfs": spike(N, {2: 3, 9: 7, 15: 10}),
            "pgmarl": spike(N, {4: 1}),
            "cbs": np.zeros(N),
        },
    )
    ep = np.arange(1, 2501)
    log = make_train_log(200 * np.exp(-ep / 200) + 30, 50 * np.exp(-ep / 200) + 0.5)
    timing = make_timing({"greedy": 0.01, "hungarian-bfs": 0.05, "pgmarl": 0.2, "cbs": 9.0})
    return ev, log, timing


@pytest.fixture
def violating() -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    i = np.arange(N)
    ev = make_eval(
        {"greedy": np.full(N, 20.0), "hungarian-bfs": 25 + i % 3, "pgmarl": 40 + i % 5},
        {"greedy": np.ones(N), "hungarian-bfs": np.zeros(N), "pgmarl": np.full(N, 2.0)},
    )
    log = make_train_log(np.full(2500, 200.0), np.full(2500, 20.0))
    timing = make_timing({"greedy": 0.3, "hungarian-bfs": 0.05, "pgmarl": 0.2})
    return ev, log, timing


# ---------------------------------------------------------------- stats


def _percentile_bootstrap(x: np.ndarray, statistic=np.mean) -> tuple[float, float]:
    res = sps.bootstrap((x,), statistic, n_resamples=9999, method="percentile",
                        rng=np.random.default_rng(0))
    return res.confidence_interval


def test_describe_uses_a_seeded_bootstrap_interval() -> None:
    x = np.array([3.0, 5.0, 4.0, 8.0, 10.0])
    df = pd.DataFrame({"g": ["b"] * 5 + ["a"], "v": [*x, 7.0]})
    out = describe(df, "g", ["v"])
    assert list(out["g"]) == ["b", "a"]  # order of appearance
    row = out.iloc[0]
    assert row["n"] == 5 and row["mean"] == pytest.approx(6.0)
    assert row["std"] == pytest.approx(x.std(ddof=1))
    assert (row["ci_low"], row["ci_high"]) == pytest.approx(_percentile_bootstrap(x))
    assert x.min() < row["ci_low"] < row["mean"] < row["ci_high"] < x.max()
    assert (row["q1"], row["median"], row["q3"], row["iqr"]) == pytest.approx((4, 5, 8, 4))
    assert (row["min"], row["max"]) == (3.0, 10.0)
    single = out.iloc[1]
    assert single["n"] == 1 and np.isnan(single["ci_low"]) and np.isnan(single["ci_high"])
    assert np.isnan(single["std"])
    wide = pd.DataFrame({"g": "c", "v": np.random.default_rng(5).normal(50, 10, 40)})
    lows = {describe(wide, "g", ["v"], rng=np.random.default_rng(s)).at[0, "ci_low"] for s in (1, 2)}
    assert len(lows) == 2  # the generator passed is the one used


def test_describe_zero_variance_and_failed_rows() -> None:
    df = pd.DataFrame({
        "s": ["x"] * 4,
        "v": [2.0, 2.0, 2.0, 99.0],
        "error": ["", np.nan, "", "libsumo crashed"],
    })
    row = describe(df, ["s"], ["v"]).iloc[0]
    assert row["n"] == 3 and row["n_failed"] == 1 and row["mean"] == 2.0
    assert np.isnan(row["ci_low"]) and np.isnan(row["ci_high"])  # too few for an interval
    assert describe(df, "s", ["v"]).equals(describe(df, "s", ["v"]))  # deterministic


def test_values_without_spread_get_an_exact_interval_or_none() -> None:
    df = pd.DataFrame({"s": "x", "success": [1.0] * 10, "collisions": 0, "conflicts": 2,
                       "makespan_s": 1800.0})
    out = describe(df, "s", ["success", "collisions", "conflicts", "makespan_s"]).set_index("metric")
    assert (out.at["success", "ci_low"], out.at["success", "ci_high"]) == pytest.approx(
        (0.025 ** (1 / 10), 1.0))  # Clopper–Pearson of 10/10
    assert (out.at["collisions", "ci_low"], out.at["collisions", "ci_high"]) == (0.0, 0.3)  # rule of three
    low, high = sps.chi2.ppf([0.025, 0.975], [40, 42]) / 2 / 10  # exact Poisson of 20 in 10 episodes
    assert (out.at["conflicts", "ci_low"], out.at["conflicts", "ci_high"]) == pytest.approx((low, high))
    assert np.isnan(out.at["makespan_s", "ci_low"])  # a time without spread has no exact interval
    assert all(out["ci_low"].fillna(-1) < out["ci_high"].fillna(0))  # never zero-width
    rates = success_rate(pd.DataFrame({"s": ["a"] * 10 + ["b"] * 4, "success": [True] * 14}), "s")
    assert rates.set_index("s").at["a", "ci_low"] == pytest.approx(0.6915, abs=1e-4)
    assert np.isnan(rates.set_index("s").at["b", "ci_low"])  # 4 episodes: too few


def test_intervals_stay_in_the_metric_domain() -> None:
    df = pd.DataFrame({"s": "x", "collisions": [0.0] * 5 + [9.0], "success": [0.0] * 5 + [1.0]})
    out = describe(df, "s", ["collisions", "success"]).set_index("metric")
    assert out.at["collisions", "ci_low"] >= 0 and out.at["success", "ci_high"] <= 1
    assert metric_domain("success") == (0.0, 1.0) and metric_domain("distance_m") == (0, np.inf)
    assert metric_domain("return") == (-np.inf, np.inf)
    assert metric_domain("delta", np.array([-1.0, 2.0]))[0] == -np.inf


def test_wilson_interval_matches_scipy() -> None:
    df = pd.DataFrame({"s": ["a"] * 10 + ["b"] * 6, "success": [True] * 9 + [False] + [True, False] * 3})
    rows = success_rate(df, "s").set_index("s")
    assert (rows.at["a", "n"], rows.at["a", "successes"], rows.at["a", "rate"]) == (10, 9, 0.9)
    assert rows.at["a", "ci_low"] == pytest.approx(0.5958, abs=1e-4)
    assert rows.at["a", "ci_high"] == pytest.approx(0.9821, abs=1e-4)
    ci = sps.binomtest(3, 6).proportion_ci(method="wilson")
    assert (rows.at["b", "ci_low"], rows.at["b", "ci_high"]) == pytest.approx((ci.low, ci.high))


def test_as_bool_reads_csv_text() -> None:
    assert list(as_bool(pd.Series(["True", "false", "1", None]))) == [True, False, True, False]
    assert list(as_bool(pd.Series([1.0, np.nan, 0.0]))) == [True, False, False]
    assert list(as_bool(pd.Series([True, pd.NA], dtype="boolean"))) == [True, False]
    with pytest.raises(ValueError):
        as_bool(pd.Series(["maybe"]))


def test_ratio_to_paired_and_unpaired() -> None:
    df = pd.DataFrame({
        "strategy": ["a", "a", "a", "base", "base"],
        "iteration": [0, 1, 2, 0, 1],
        "steps": [10.0, 20.0, 30.0, 10.0, 10.0],
    })
    paired = ratio_to(df, "strategy", "steps", "base", pair_on="iteration").set_index("strategy")
    assert paired.at["a", "ratio"] == pytest.approx(1.5) and paired.at["a", "n"] == 2
    assert paired.at["base", "ratio"] == 1.0
    unpaired = ratio_to(df, "strategy", "steps", "base").set_index("strategy")
    assert unpaired.at["a", "ratio"] == pytest.approx(2.0)
    median = ratio_to(df, "strategy", "steps", "base", stat="median").set_index("strategy")
    assert median.at["a", "value"] == 20.0
    with pytest.raises(KeyError):
        ratio_to(df, "strategy", "steps", "missing")


def test_ratio_interval_is_paired_and_non_negative() -> None:
    rng = np.random.default_rng(3)
    base = rng.uniform(10, 100, 30)
    df = pd.DataFrame({
        "strategy": ["a"] * 30 + ["base"] * 30,
        "iteration": np.tile(np.arange(30), 2),
        "steps": np.concatenate([1.1 * base, base]),  # exactly 1.1× on every pair
    })
    paired = ratio_to(df, "strategy", "steps", "base", pair_on="iteration").set_index("strategy")
    assert paired.at["a", "ratio"] == pytest.approx(1.1)
    assert (paired.at["a", "ci_low"], paired.at["a", "ci_high"]) == pytest.approx((1.1, 1.1))
    unpaired = ratio_to(df, "strategy", "steps", "base").set_index("strategy")
    assert 0 <= unpaired.at["a", "ci_low"] < 1.1 < unpaired.at["a", "ci_high"]


def test_seed_level_intervals_across_seed_means() -> None:
    df = pd.DataFrame({
        "variant": "v1",
        "seed": [0, 0, 1, 1, 2, 2],
        "steps": [1.0, 3.0, 4.0, 6.0, 8.0, 10.0],  # seed means 2, 5, 9
    })
    row = seed_level(df, "variant", ["steps"]).iloc[0]
    means = np.array([2.0, 5.0, 9.0])
    assert row["n"] == 3 and row["mean"] == pytest.approx(means.mean())
    assert (row["ci_low"], row["ci_high"]) == pytest.approx(_percentile_bootstrap(means))
    assert row["iqm"] == pytest.approx(5.25)  # mean of 3, 4, 6, 8
    assert 1.0 <= row["iqm_ci_low"] < row["iqm"] < row["iqm_ci_high"] <= 10.0


def test_seed_level_bootstrap_resamples_whole_seeds() -> None:
    # Within-seed spread is large, between-seed spread is nil: resampling seeds
    # (not episodes) must give a zero-width interval.
    df = pd.DataFrame({"variant": "v", "seed": np.repeat([0, 1, 2], 4),
                       "steps": np.tile([0.0, 10.0, 20.0, 30.0], 3)})
    row = seed_level(df, "variant", ["steps"]).iloc[0]
    assert row["iqm"] == pytest.approx(15.0)
    assert row["iqm_ci_low"] == pytest.approx(15.0) and row["iqm_ci_high"] == pytest.approx(15.0)
    one = seed_level(df[df["seed"] == 0], "variant", ["steps"]).iloc[0]
    assert one["n"] == 1 and np.isnan(one["iqm_ci_low"])
    ragged = seed_level(df.iloc[:-1], "variant", ["steps"]).iloc[0]
    assert 0.0 <= ragged["iqm_ci_low"] <= ragged["iqm"] <= ragged["iqm_ci_high"] <= 30.0


def test_training_curve_is_a_trailing_mean_per_seed() -> None:
    log = make_train_log(np.array([4.0, 2.0, 0.0, 6.0]), np.zeros(4), seeds=2)
    curve = training_curve(log, "total_steps", window=2)
    assert list(curve.columns) == [0, 1]
    assert list(curve[0]) == [4.0, 3.0, 1.0, 3.0]
    assert list(curve[1]) == [5.0, 4.0, 2.0, 4.0]


# ---------------------------------------------------------------- markdown


def test_table_text() -> None:
    df = pd.DataFrame(
        {"name": ["a|b", "c"], "x": [1.234, np.nan], "k": [3, 4], "ok": [True, False]}
    )
    assert table(df, floatfmt=".1f") == (
        "| name | x | k | ok |\n"
        "| --- | ---: | ---: | --- |\n"
        "| a\\|b | 1.2 | 3 | yes |\n"
        "| c | n/a | 4 | no |"
    )


def test_strategy_table_formats_each_strategy(agreeing) -> None:
    ev = agreeing[0]
    ev = pd.concat([ev, ev.iloc[[0]].assign(error="crash")], ignore_index=True)
    text = strategy_table(ev, ["total_steps"])
    lines = text.splitlines()
    assert lines[0].startswith("| Strategy | n | total steps mean [95% CI] | total steps median")
    pg = next(line for line in lines if line.startswith("| PG-MARL "))
    x = (28 + np.arange(N) % 2).astype(float)
    low, high = _percentile_bootstrap(x)
    assert f"| {x.mean():.1f} [{low:.1f}, {high:.1f}] | 28.5 (1.0) | 100% [83%, 100%] |" in pg
    assert pg.endswith("| 0.0333 |")  # 20 × 1 ms over 20 × 30 decisions
    assert "1 run(s) ended with an error" in text
    episodes = pd.DataFrame({"strategy": ["s"] * 6, "makespan_s": [10.0, 20.0] * 3,
                             "success": [True, False] * 3, "compute_s": [0.5, 1.5] * 3,
                             "decisions": [100, 100] * 3})
    row = strategy_table(episodes, ["makespan_s"]).splitlines()[2]
    assert row.endswith("| 50% [19%, 81%] | 10 |")
    two = strategy_table(episodes.iloc[:2], ["makespan_s"]).splitlines()[2]
    assert "| 15.0 [too few] |" in two and "| 50% [too few] |" in two  # not the min–max of two values


# ---------------------------------------------------------------- claims


def test_claims_agree_on_data_built_to_satisfy_them(agreeing) -> None:
    checked = check_claims(*agreeing).set_index("claim")
    assert (checked["verdict"] == "agrees").all(), checked.loc[checked["verdict"] != "agrees"]
    text = paper_claims(*agreeing)
    assert text.count("**agrees**") == len(checked) and "**disagrees**" not in text
    assert "ratio 1.096" in checked.at["b", "evidence"]  # 28.5 / 26
    assert "3 outlier episode(s)" in checked.at["f", "evidence"]


def test_claims_disagree_on_data_built_to_violate_them(violating) -> None:
    checked = check_claims(*violating).set_index("claim")
    assert (checked["verdict"] == "disagrees").all(), checked.loc[checked["verdict"] != "disagrees"]
    assert paper_claims(*violating).count("**disagrees**") == len(checked)


def test_claims_unchecked_when_strategies_are_missing(agreeing) -> None:
    ev, log, _ = agreeing
    checked = check_claims(ev[ev["strategy"] != "hungarian-bfs"], log, None).set_index("claim")
    for claim in ("a", "b", "d", "f"):
        assert checked.at[claim, "verdict"] == "could not be checked"
    assert checked.at["c", "verdict"] == "agrees"
    with pytest.raises(ValueError, match="variant"):
        check_claims(ev.assign(variant=np.where(ev.index % 2, "x", "y")), log, None)


# ---------------------------------------------------------------- figures


def _saves(fig: Figure, tmp_path, name: str) -> None:
    assert isinstance(fig, Figure)
    path = tmp_path / f"{name}.png"
    fig.savefig(path, dpi=40)
    assert path.stat().st_size > 0


def test_training_figures(agreeing, tmp_path) -> None:
    log = make_train_log(np.linspace(100, 30, 300), np.linspace(20, 0, 300), seeds=3)
    fig = training_steps(log, window=20)
    (ax,) = fig.axes
    assert len(ax.lines) == 2 and any(isinstance(c, PolyCollection) for c in ax.collections)
    _saves(fig, tmp_path, "fig2")
    fig = training_collisions(agreeing[1].drop(columns="seed"))
    assert len(fig.axes) == 1 and not fig.axes[0].collections
    _saves(fig, tmp_path, "fig3")


def test_box_figures(agreeing, tmp_path) -> None:
    ev = agreeing[0]
    for fn, name in ((steps_box, "fig4"), (collisions_box, "fig6")):
        fig = fn(ev)
        (ax,) = fig.axes
        assert len(ax.patches) == 4  # one box per strategy
        assert [t.get_text().split("\n")[0] for t in ax.get_xticklabels()] == [
            "Greedy", "Auction+BFS", "PG-MARL", "cbs"]
        _saves(fig, tmp_path, name)


def test_compute_time_figure(agreeing, tmp_path) -> None:
    fig = compute_time(agreeing[2])
    (ax,) = fig.axes
    assert len(ax.patches) == 5  # four execution bars, one training bar
    assert ax.get_yscale() == "log"  # 30 s vs 0.01 s
    assert any("ms\nper decision" in t.get_text() for t in ax.texts)
    _saves(fig, tmp_path, "fig5")


def test_durations_read_in_their_own_unit() -> None:
    assert [duration(x) for x in (3.2, 0.0451, 2.06e-7, 1e-3)] == ["3.2 s", "45.1 ms", "0.206 µs", "1 ms"]


def _drawn_texts(fig: Figure) -> list:
    """The texts a figure draws: tick labels within each axis's view, titles, axis labels, legends."""
    out = [t for t in (fig._suptitle,) if t is not None]
    for ax in fig.axes:
        out += [ax.title, ax.xaxis.label, ax.yaxis.label]
        for axis, (low, high) in ((ax.xaxis, sorted(ax.get_xlim())), (ax.yaxis, sorted(ax.get_ylim()))):
            out += [t.label1 for t in axis.get_major_ticks()
                    if t.label1.get_visible() and low <= t.get_loc() <= high]
    out += [t for legend in fig.legends for t in legend.get_texts()]
    return [t for t in out if t.get_visible() and t.get_text().strip()]


def _texts_overlap(fig: Figure) -> list[tuple[str, str]]:
    """Pairs of drawn texts whose boxes overlap."""
    fig.canvas = FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in _drawn_texts(fig)]
    return [(a, b) for i, (a, box_a) in enumerate(boxes) for b, box_b in boxes[i + 1:]
            if box_a.overlaps(box_b)]


def test_episode_boxes(tmp_path) -> None:
    names = ["hungarian-bfs-replan", "hungarian-bfs", "pgmarl-learned-yield", "nexthop", "sumo-taxi",
             "greedy"]
    episodes = pd.DataFrame({
        "strategy": names * 3,
        "makespan_s": np.arange(18) * 10.0 + 100,
        "distance_m": np.arange(18) * 50.0 + 900,
        "conflicts": np.arange(18) % 4,
        "error": [""] * 17 + ["timeout in libsumo"],
    })
    fig = episode_boxes(episodes)
    assert len(fig.axes) == 3 and all(len(ax.patches) == 6 for ax in fig.axes)
    assert "1 crashed" in fig.get_suptitle()
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels[0] == "hungarian-bfs-replan (n=3)" and "greedy (n=2)" in labels  # the tables' names
    titles = " ".join(ax.get_title() for ax in fig.axes)
    assert "Fleet conflicts" in titles and "Cell-sharing" not in titles and "Auction" not in " ".join(labels)
    assert _texts_overlap(fig) == []
    _saves(fig, tmp_path, "episodes")


def test_network_map(tmp_path) -> None:
    edges = pd.DataFrame({
        "edge": ["e1", "e1", "e2", "e3"],
        "x0": [0, 50, 100, 0], "y0": [0, 0, 0, 0],
        "x1": [50, 100, 100, 0], "y1": [0, 0, 100, 100],
    })
    depots = pd.DataFrame({"x": [0.0], "y": [0.0], "label": ["depot"]})
    tasks = pd.DataFrame({"x": [100.0, 0.0], "y": [100.0, 100.0]})
    fig = network_map(edges, ["e1", "unknown"], depots, tasks, "District")
    (ax,) = fig.axes
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert [len(c.get_segments()) for c in lines] == [4, 2]  # every road, closed (both e1 pieces)
    assert sum(isinstance(c, PathCollection) for c in ax.collections) == 2
    assert ax.get_aspect() == 1.0 and ax.get_title() == "District"
    assert [t.get_text() for t in ax.texts] == ["depot"]
    _saves(fig, tmp_path, "map")


def _legend_texts(fig: Figure) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_network_map_draws_lane_and_timed_closures(tmp_path) -> None:
    edges = pd.DataFrame({"edge": ["a", "b", "c_x"], "x0": [0, 0, 0], "y0": [0, 10, 20],
                          "x1": [10, 10, 10], "y1": [0, 10, 20]})
    closures = pd.DataFrame({"target": ["a", "b_1", "c_x", "zz_0"], "begin_s": [0.0, 300, 0, 0],
                             "end_s": [np.inf, 900, 600, np.inf], "source": "closures.csv"})
    fig = network_map(edges, closures, pd.DataFrame(columns=["x", "y"]),
                      pd.DataFrame(columns=["x", "y"]))
    texts = _legend_texts(fig)
    assert "edge closed by the network, the whole run (1)" in texts
    assert "edge closed during the run (see the closure timeline) (1)" in texts  # c_x: an edge id with _
    assert "lane closed during the run (see the closure timeline) (1)" in texts  # b_1; zz_0 unknown
    dashed = [c for c in fig.axes[0].collections
              if isinstance(c, LineCollection) and c.get_linestyle()[0][1] is not None]
    assert len(dashed) == 2
    _saves(fig, tmp_path, "lanes")


def test_map_labels_do_not_overlap() -> None:
    points = pd.DataFrame({"x": [0.0, 0.5, 1.0, 100.0], "y": [0.0, 0.5, 0.0, 100.0],
                           "label": ["depot 0", "depot 1", "t0", "t1"]})
    edges = pd.DataFrame({"edge": ["e"], "x0": [0.0], "y0": [0.0], "x1": [100.0], "y1": [100.0]})
    fig = network_map(edges, [], points.iloc[:2], points.iloc[2:])
    fig.canvas = FigureCanvasAgg(fig)
    fig.draw(fig.canvas.get_renderer())
    boxes = [t.get_window_extent() for t in fig.axes[0].texts]
    assert len(boxes) == 4
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not a.overlaps(b), (a, b)


def test_routes_map_and_closure_timeline(tmp_path) -> None:
    edges = pd.DataFrame({"edge": ["a", "b"], "x0": [0, 10], "y0": [0, 0], "x1": [10, 10],
                          "y1": [0, 10]})
    traj = pd.DataFrame({"time_s": [1.0, 2.0, 3.0, 1.0, 2.0], "vehicle": ["v0"] * 3 + ["v1"] * 2,
                         "x": [0.0, 5, 10, 10, 10], "y": [0.0, 0, 0, 0, 5]})
    fig = routes_map(edges, traj, ["a"], title="Routes of greedy")
    assert len(fig.axes[0].lines) == 6  # per vehicle: path, start, end
    assert {"v0 (3 s)", "v1 (2 s)"} <= set(_legend_texts(fig))
    _saves(fig, tmp_path, "routes")
    closures = pd.DataFrame({"target": ["a", "b_0"], "begin_s": [0.0, 300.0],
                             "end_s": [np.inf, 900.0], "source": ["--close", "x.xml"]})
    fig = closure_timeline(pd.concat([closures, closures.iloc[[1]].assign(begin_s=550.0, end_s=580.0)])
                           .assign(permanent=False),
                           horizon_s=600)
    (ax,) = fig.axes
    (collection,) = ax.collections
    corners = (p.vertices[:4].T for p in collection.get_paths())
    bars = [(x.min(), x.max() - x.min(), y.mean()) for x, y in corners]
    assert bars == [(0.0, 600.0, 0.0), (300.0, 300.0, 1.0), (550.0, 30.0, 1.0)]  # a row per target
    assert [t.get_text() for t in ax.get_yticklabels()] == ["a", "b_0"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["--close", "x.xml"]
    _saves(fig, tmp_path, "timeline")
    assert closure_timeline(closures.iloc[:0]).axes[0].get_title().endswith("none during the run")


def test_closure_timeline_shows_the_runs_closures_only() -> None:
    walls = pd.DataFrame({"target": [f"w{i}" for i in range(98)], "begin_s": 0.0, "end_s": 86400.0,
                          "source": "walls.xml", "permanent": True})
    run = pd.DataFrame({"target": ["a", "b", "late"], "begin_s": [30.0, 100.0, 5000.0],
                        "end_s": [600.0, np.inf, 6000.0], "source": "closures.csv", "permanent": False})
    fig = closure_timeline(pd.concat([walls, run]), horizon_s=1800, begin_s=0.0)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_yticklabels()] == ["a", "b"]
    assert "98 permanent closure(s) of the network not shown" in ax.get_title()
    assert "1 outside the simulated time, never applied" in ax.get_title()
    assert fig.get_size_inches()[1] < 4  # two bars, not a hundred
    shifted = closure_timeline(run.assign(begin_s=run.begin_s + 25200, end_s=run.end_s + 25200),
                               horizon_s=1800, begin_s=25200.0)
    assert shifted.axes[0].get_xlim()[0] == 25200.0
    assert len(shifted.axes[0].collections[0].get_paths()) == 2


def test_closure_timeline_of_many_closures_is_one_collection() -> None:
    many = pd.DataFrame({"target": [f"e{i % 500}" for i in range(100_000)], "begin_s": 1.0, "end_s": 2.0,
                         "source": "c.csv", "permanent": False})
    fig = closure_timeline(many, horizon_s=600)
    assert len(fig.axes[0].collections[0].get_paths()) == 100_000
    assert fig.get_size_inches()[1] <= 0.4 * 60 + 1.6
    assert fig.axes[0].get_ylabel() == "500 closed edges or lanes"


def test_ablation_bars(tmp_path) -> None:
    df = pd.DataFrame({
        "variant": np.repeat(["paper", "ng-shaping", "no-shaping"], 6),
        "seed": np.tile([0, 0, 1, 1, 2, 2], 3),
        "total_steps": np.arange(18, dtype=float),
        "collisions": np.zeros(18),
    })
    summary = seed_level(df, "variant", ["total_steps", "collisions"])
    fig = ablation_bars(summary, "total_steps")
    (ax,) = fig.axes
    assert len(ax.patches) == 3
    iqm_fig = ablation_bars(summary, "total_steps", stat="iqm")
    heights = [p.get_height() for p in iqm_fig.axes[0].patches]
    assert heights == pytest.approx(list(summary.loc[summary["metric"] == "total_steps", "iqm"]))
    assert "interquartile" in iqm_fig.axes[0].get_ylabel()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["paper", "ng-shaping", "no-shaping"]
    _saves(fig, tmp_path, "ablation")


def test_public_names_are_exported() -> None:
    for name in analysis.__all__:
        assert callable(getattr(analysis, name))


# ---------------------------------------------------------------- report builders

INTERVAL = re.compile(
    r"(-?\d+(?:\.\d+)?)(%?) \[(-?\d+(?:\.\d+)?)%?, (-?\d+(?:\.\d+)?)%?\]"
)


def _column(kind: str, rng: np.random.Generator, size: int, high: float) -> np.ndarray:
    if kind == "equal":
        return np.full(size, high / 2)
    if kind == "zero":
        return np.zeros(size)
    return np.where(rng.random(size) < 0.7, 0.0, rng.uniform(0, high, size)).round()


def _sumo_report(n: int, kind: str):
    from pgmarl_sumo.runs.sumo_run import EPISODE_COLUMNS, SumoReport
    from pgmarl_sumo.sumo.config import RunConfig

    rng = np.random.default_rng(n)
    rows = []
    for strategy in ("pgmarl", "hungarian-bfs-replan", "greedy"):
        for ep in range(n):
            row = dict.fromkeys(EPISODE_COLUMNS, 0)
            row |= {"strategy": strategy, "episode": ep, "n_tasks": 6, "decisions": 10,
                    "error": "libsumo crashed" if kind == "failed" else ""}
            for col, high in (("makespan_s", 900), ("distance_m", 5000), ("conflicts", 6),
                              ("collisions", 3), ("near_misses", 8), ("teleports", 4)):
                row[col] = float(_column(kind, rng, 1, high)[0])
            row["success"] = bool(kind == "varied" and rng.random() < 0.5)
            rows.append(row)
    timing = {"wall_s": 1.0, "sumo_s": 0.5, "controller_s": 0.1, "train_s": 0.0}
    empty = pd.DataFrame()
    return SumoReport(RunConfig(scenario="district10", episodes=n),
                      pd.DataFrame(rows), empty, empty, pd.DataFrame(columns=["target"]),
                      {"timing": timing}, empty, empty, empty)


def _paper_report(n: int, kind: str):
    from pgmarl_sumo.runs.paper import PaperConfig, PaperReport

    rng = np.random.default_rng(n)
    frames = []
    for strategy in ("greedy", "hungarian-bfs", "pgmarl"):
        frames.append(pd.DataFrame({
            "strategy": strategy, "iteration": np.arange(n),
            "total_steps": _column(kind, rng, n, 200) + (kind == "varied"),
            "collisions": _column(kind, rng, n, 10), "makespan": _column(kind, rng, n, 70),
            "success": kind == "varied", "exec_s": 0.01, "decisions": 30,
        }))
    log = make_train_log(np.linspace(100, 30, 20), np.linspace(9, 0, 20))
    timing = make_timing({"greedy": 0.01, "hungarian-bfs": 0.05, "pgmarl": 0.2})
    return PaperReport(PaperConfig(tests=n), None, log, pd.concat(frames, ignore_index=True),
                       timing, pd.DataFrame(), [None] * n)


def _study_report(n: int, kind: str):
    from pgmarl_sumo.runs.ablation import StudyConfig, StudyReport

    rng = np.random.default_rng(n)
    rows = []
    for variant in ("paper", "hungarian-bfs"):
        for seed in range(n):
            size = 3
            rows.append(pd.DataFrame({
                "setting": "paper-map", "variant": variant, "seed": seed,
                "iteration": np.arange(size),
                "success": (rng.random(size) < 0.5) if kind == "varied" else kind == "equal",
                "total_steps": _column(kind, rng, size, 200) + 1,
                "collisions": _column(kind, rng, size, 10), "vetoes": 0, "yields": 0,
                "makespan": _column(kind, rng, size, 100) + 1,
            }))
    cfg = StudyConfig(variants=("paper",), references=("hungarian-bfs",), seeds=n, tests=3)
    return StudyReport(cfg, pd.concat(rows, ignore_index=True), pd.DataFrame({"seed": [0]}),
                       "Ablation")


@pytest.mark.parametrize("build", [_sumo_report, _paper_report, _study_report])
@pytest.mark.parametrize("kind", ["varied", "equal", "zero", "failed"])
@pytest.mark.parametrize("n", [1, 2, 6])
def test_report_intervals_stay_in_their_domain(build, kind: str, n: int) -> None:
    text = build(n, kind).summary()
    found = INTERVAL.findall(text)
    for value, pct, low, high in found:
        value, low, high = float(value), float(low), float(high)
        assert 0 <= low <= value <= high, (value, low, high)
        if pct:
            assert high <= 100
    if n == 1 and kind != "failed":
        assert "[too few]" in text
    if n >= 5 and kind == "varied":
        assert found
    if n >= 5 and kind == "zero":
        assert " [0, 0]" not in text and " [0.0, 0.0]" not in text  # never zero-width
    assert "−" not in text and " [-" not in text


def test_the_report_shows_a_long_manifest_list_cut_short(tmp_path) -> None:
    from pgmarl_sumo.analysis.html import MAX_ROWS, write_report

    closures = [{"target": f"e{i}", "begin_s": i} for i in range(MAX_ROWS + 700)]
    (tmp_path / "manifest.json").write_text(json.dumps({"tool": "pgmarl-sumo", "closures": closures}))
    page = write_report(tmp_path).read_text()
    assert "... 700 more in the file" in page
    assert f"&quot;e{MAX_ROWS - 1}&quot;" in page and f"&quot;e{MAX_ROWS}&quot;" not in page
