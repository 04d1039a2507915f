"""Where E1's rows post their idle vehicles, and how far that is from the requests they are tested on.

Per scenario and row that posts vehicles (``vrp-centroids``, ``vrp-value-sN``), per time bin: how many
posts there are and the mean free-flow seconds from the nearest post to each of the 20 test episodes'
requests (all of them, whatever their bin). With ``--one-bin REPORT`` it also runs ``vrp-value-s0…s2``
with V pooled over one bin as long as the horizon (posts fixed for the whole episode) on the same test
episodes, in this process, and prints their paired ratio of mean completion against ``vrp-centroids``
of the sweep's ``REPORT/episodes.csv``: a check outside the pre-registration of whether the moving
posts are what loses.

    python examples/e1_posts.py
    python examples/e1_posts.py --one-bin runs/exp-arrivals/report
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo.analysis.paired import paired_comparison
from pgmarl_sumo.sumo import value
from pgmarl_sumo.sumo.adapter import load_network
from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, prepare
from pgmarl_sumo.sumo.rerouters import sumocfg_closures
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.strategies import make_controller
from pgmarl_sumo.sumo.tasks import usable_arcs
from pgmarl_sumo.sumo.worker import run_job
from pgmarl_sumo.sumo_nets import scenario_path

LEARNED = ("vrp-value-s0", "vrp-value-s1", "vrp-value-s2")


def e1_config(scenario: str, strategies: tuple[str, ...]) -> RunConfig:
    """E1's setting (``examples/exp-arrivals.toml``) on ``scenario``."""
    return RunConfig(scenario=scenario_path(scenario), fleet=3, tasks=12, arrivals="poisson:30",
                     hotspots="3:300", horizon_s=3600, objective="completion", episodes=20, seed=1,
                     closures=(), strategies=strategies)


def posts(scenario: str) -> None:
    prepared = prepare(e1_config(scenario, ("vrp-centroids", *LEARNED)))
    net = load_network(prepared.cfg.scenario)
    sumocfg_closures(prepared.cfg.scenario).validate(net).apply(net, 0.0)  # as the episode starts
    topo, arcs, limits = net.topology, usable_arcs(net), net.speed_limit
    speed = np.where(np.isfinite(limits) & (limits > 0), limits, value.DEFAULT_SPEED_MPS)
    tests = tuple(t for _, tasks, _ in prepared.plans for t in tasks)
    times = value.free_flow_times(topo, arcs, speed, tests)  # (junctions, test requests)
    with tempfile.TemporaryDirectory() as work:
        jobs, _ = episode_jobs(prepared, Path(work), {})
    for job in (j for j in jobs if j.episode == 0):
        c = make_controller(job.strategy, net, TurnRouter(net, "length"), None, np.random.default_rng(0))
        c.use(job)
        c.learn()
        if job.strategy == "vrp-centroids":
            by_bin = [topo.arc_dst[c.centre_arcs]]
        else:
            by_bin = c.posts_by_bin
        near = [f"{times[p].min(axis=0).mean():.1f}" if len(p) else "–" for p in by_bin]
        print(f"{scenario} {job.strategy}: posts per bin {[len(p) for p in by_bin]}; "
              f"mean s from the nearest post to a test request, per bin: {', '.join(near)}")


def one_bin(scenario: str, report: Path) -> None:
    value.BIN_S = 3600.0  # one bin: V pooled over the horizon
    prepared = prepare(e1_config(scenario, LEARNED))
    with tempfile.TemporaryDirectory() as work:
        jobs, _ = episode_jobs(prepared, Path(work), {})
        rows = [{**run_job(j), "strategy": f"{j.strategy} (one bin)", "episode": j.episode} for j in jobs]
    swept = pd.read_csv(report / "episodes.csv")
    here = swept.scenario.map(lambda s: Path(s).stem) == scenario
    swept = swept[here & (swept.strategy == "vrp-centroids")]
    both = pd.concat([swept, pd.DataFrame(rows)[["strategy", "episode", "completion_mean_s", "success",
                                                 "distance_m"]]])
    t = paired_comparison(both, "completion_mean_s", "vrp-centroids")
    km = both.groupby("strategy").distance_m.mean() / 1000
    for name, r in t.iterrows():
        print(f"{scenario} {name}: ÷ vrp-centroids {r.ratio_gmean:.3f} "
              f"[{r.ratio_low:.3f}, {r.ratio_high:.3f}] ({r.wins:.0f} / {r.ties:.0f} / {r.losses:.0f}), "
              f"{km[name]:.1f} km per episode")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", default="district10,irregular")
    p.add_argument("--one-bin", type=Path, metavar="REPORT", help="also run V pooled over one bin")
    args = p.parse_args()
    for scenario in args.scenarios.split(","):
        posts(scenario)
    for scenario in args.scenarios.split(",") if args.one_bin else ():
        one_bin(scenario, args.one_bin)


if __name__ == "__main__":
    main()
