"""SumoFleetEnv rollout throughput against bare ``simulationStep`` and the ``run`` loop, in one run.

Per episode (tasks, depots and SUMO seed drawn by ``SumoFleetEnv.reset(seed)``,
district10 unless ``--scenario`` names another bundled one or a ``.sumocfg``), three
loops over the same SUMO command line (the episode's, outputs included), one after
the other in this process:

- ``bare``: ``simulationStep`` alone, no fleet, for as many steps as the env episode took;
- ``run``: the ``run`` loop of the same episode (:class:`ControlledEpisode`, ``nexthop``);
- ``env``: the env episode, every deciding agent taking action 4 (the broadcast hop), i.e. the
  same choices as ``nexthop``; ``--traci`` adds the env with ``own_process=True``.

Times are wall seconds including SUMO's start and close. Printed: SUMO steps/s
of each loop and its ratio to ``bare``, agent decisions/s of the env, and the
env's share of time inside ``simulationStep``.

    python benchmarks/bench_sumo_env.py [--episodes 3] [--fleet 3] [--tasks 6] [--horizon 900] [--demand 1]
                                        [--traci]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.env import SumoFleetEnv
from pgmarl_sumo.sumo.job import sumo_command
from pgmarl_sumo.sumo.sim import Simulator
from pgmarl_sumo.sumo_nets import BUNDLED, scenario_path


def env_episode(env: SumoFleetEnv, seed: int) -> tuple[float, int, int, float]:
    """(wall s, SUMO steps, agent decisions, s inside simulationStep) of one hop-following episode."""
    t0 = time.perf_counter()
    _, infos = env.reset(seed=seed)
    decisions = 0
    while env.agents:
        decisions += sum(infos[a]["acting"] for a in env.agents)
        _, _, _, _, infos = env.step({a: STAY for a in env.agents if infos[a]["acting"]})
    wall = time.perf_counter() - t0
    ep = env.episode
    return wall, int(round(ep.last_t - ep.job.begin_s)), decisions, ep.sim.sumo_s


def bare(job, steps: int) -> float:
    sim = Simulator()
    t0 = time.perf_counter()
    sim.start(sumo_command(job))
    for _ in range(steps):
        sim.step()
    sim.close()
    return time.perf_counter() - t0


def run_loop(job) -> tuple[float, int]:
    t0 = time.perf_counter()
    steps = sum(1 for _ in ControlledEpisode(job).steps())
    return time.perf_counter() - t0, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="district10", help="a bundled name or a .sumocfg path")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--fleet", type=int, default=3)
    ap.add_argument("--tasks", type=int, default=6)
    ap.add_argument("--horizon", type=float, default=900.0)
    ap.add_argument("--demand", type=float, default=1.0, help="scale of the background traffic")
    ap.add_argument("--traci", action="store_true", help="also the env with SUMO in a child process (traci)")
    args = ap.parse_args()
    scenario = scenario_path(args.scenario) if args.scenario in BUNDLED else Path(args.scenario)
    cfg = RunConfig(scenario=scenario, fleet=args.fleet, tasks=args.tasks,
                    horizon_s=args.horizon, demand=args.demand)
    env = SumoFleetEnv(cfg)
    tot = {k: np.zeros(2) for k in ("bare", "run", "env", "traci")}  # (wall s, steps)
    decisions, inside = 0, 0.0
    for seed in range(args.episodes):
        wall, steps, dec, sumo_s = env_episode(env, seed)
        tot["env"] += (wall, steps)
        decisions += dec
        inside += sumo_s
        job = env.episode.job
        Path(job.out_dir).mkdir(parents=True)  # the env removed its episode's outputs
        tot["bare"] += (bare(job, steps), steps)
        tot["run"] += run_loop(job)
    env.close()
    if args.traci:
        tenv = SumoFleetEnv(cfg, own_process=True)
        for seed in range(args.episodes):
            wall, steps, _, _ = env_episode(tenv, seed)
            tot["traci"] += (wall, steps)
        tenv.close()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{args.scenario}, fleet {args.fleet}, tasks {args.tasks}, demand ×{args.demand:g}, "
          f"{args.episodes} episodes; load {load}")
    base = tot["bare"][1] / tot["bare"][0]
    print(f"{'loop':<12}{'SUMO steps':>11}{'wall s':>9}{'steps/s':>10}{'÷ bare':>8}")
    for name, (wall, steps) in tot.items():
        if steps:
            print(f"{name:<12}{int(steps):>11}{wall:>9.2f}{steps / wall:>10.0f}{steps / wall / base:>8.2f}")
    wall = tot["env"][0]
    print(f"env: {decisions} agent decisions, {decisions / wall:.0f} decisions/s; "
          f"{inside / wall:.0%} of its wall time inside simulationStep")


if __name__ == "__main__":
    main()
