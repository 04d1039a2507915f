"""SumoFleetEnv's own time against stepping SUMO itself for the same vehicles, in one run.

Per episode (tasks, depots and SUMO seed drawn by ``SumoFleetEnv.reset(seed)``,
district10 unless ``--scenario`` names another bundled one or a ``.sumocfg``), one
after the other in this process:

- ``env``: the env episode, every deciding agent taking action 4 (the broadcast hop);
  its wall time from ``reset`` to the end, and inside it the seconds of
  ``simulationStep`` (the same simulation: the fleet and the background traffic) and of
  SUMO's start and close;
- ``bare``: ``simulationStep`` alone on the episode's SUMO command line, no fleet, for as
  many steps (for scale);
- ``run``: the ``run`` loop of the same episode (``ControlledEpisode``, ``nexthop``);
  ``--traci`` adds the env with ``own_process=True``.

The headline is ``env ÷ simulationStep``: the env's wall time less SUMO's start and
close, over its time inside ``simulationStep`` (1.00 would be an env that costs
nothing). Also printed: env steps/s (``env.step`` calls), agent decisions/s, SUMO
steps/s of each loop. Wall seconds; the first episode is a warm-up and is not counted.

    python benchmarks/bench_sumo_env.py [--episodes 3] [--fleet 5] [--tasks 20] [--horizon 1800]
                                        [--demand 1] [--traci]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.sumo import env as env_module
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.env import SumoFleetEnv
from pgmarl_sumo.sumo.job import sumo_command
from pgmarl_sumo.sumo.sim import Simulator
from pgmarl_sumo.sumo_nets import BUNDLED, scenario_path


class TimedSimulator(Simulator):
    """The env's simulator, with SUMO's start and close timed (``lifecycle_s``)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.lifecycle_s = 0.0

    def start(self, args: list[str]) -> None:
        t0 = time.perf_counter()
        super().start(args)
        self.lifecycle_s += time.perf_counter() - t0

    def close(self) -> None:
        t0 = time.perf_counter()
        super().close()
        self.lifecycle_s += time.perf_counter() - t0


def env_episode(env: SumoFleetEnv, seed: int) -> dict:
    """One hop-following episode: wall s, SUMO steps, env steps, decisions, s in simulationStep, s in
    SUMO's start and close."""
    t0 = time.perf_counter()
    _, infos = env.reset(seed=seed)
    steps = decisions = 0
    while env.agents:
        decisions += sum(infos[a]["acting"] for a in env.agents)
        _, _, _, _, infos = env.step({a: STAY for a in env.agents if infos[a]["acting"]})
        steps += 1
    wall = time.perf_counter() - t0
    ep = env.episode
    return {"wall": wall, "sumo_steps": int(round(ep.last_t - ep.job.begin_s)), "env_steps": steps,
            "decisions": decisions, "sumo_s": ep.sim.sumo_s, "lifecycle_s": ep.sim.lifecycle_s}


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
    ap.add_argument("--episodes", type=int, default=3, help="counted episodes (after one warm-up)")
    ap.add_argument("--fleet", type=int, default=5)
    ap.add_argument("--tasks", type=int, default=20)
    ap.add_argument("--horizon", type=float, default=1800.0)
    ap.add_argument("--demand", type=float, default=1.0, help="scale of the background traffic")
    ap.add_argument("--traci", action="store_true", help="also the env with SUMO in a child process (traci)")
    args = ap.parse_args()
    scenario = scenario_path(args.scenario) if args.scenario in BUNDLED else Path(args.scenario)
    cfg = RunConfig(scenario=scenario, fleet=args.fleet, tasks=args.tasks,
                    horizon_s=args.horizon, demand=args.demand)
    env_module.Simulator = TimedSimulator  # the env's simulations, timed
    env = SumoFleetEnv(cfg)
    tot = {k: np.zeros(2) for k in ("bare", "run", "env", "traci")}  # (wall s, SUMO steps)
    inner = dict.fromkeys(("env_steps", "decisions", "sumo_s", "lifecycle_s"), 0.0)
    env_episode(env, 10_000)  # warm-up: imports, caches, the run loop's compiled executor
    warm = env.episode.job
    Path(warm.out_dir).mkdir(parents=True)
    run_loop(warm)
    load0 = os.getloadavg()[0]
    for seed in range(args.episodes):
        e = env_episode(env, seed)
        tot["env"] += (e["wall"], e["sumo_steps"])
        for k in inner:
            inner[k] += e[k]
        job = env.episode.job
        Path(job.out_dir).mkdir(parents=True)  # the env removed its episode's outputs
        tot["bare"] += (bare(job, e["sumo_steps"]), e["sumo_steps"])
        tot["run"] += run_loop(job)
    env.close()
    if args.traci:
        tenv = SumoFleetEnv(cfg, own_process=True)
        for seed in range(args.episodes):
            e = env_episode(tenv, seed)
            tot["traci"] += (e["wall"], e["sumo_steps"])
        tenv.close()
    print(f"{args.scenario}, fleet {args.fleet}, tasks {args.tasks}, demand ×{args.demand:g}, "
          f"{args.episodes} episodes; load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after")
    print(f"{'loop':<8}{'SUMO steps':>11}{'wall s':>9}{'steps/s':>10}{'÷ bare':>8}")
    base = tot["bare"][1] / tot["bare"][0]
    for name, (wall, steps) in tot.items():
        if steps:
            print(f"{name:<8}{int(steps):>11}{wall:>9.2f}{steps / wall:>10.0f}{steps / wall / base:>8.2f}")
    wall = tot["env"][0]
    own = wall - inner["lifecycle_s"]
    print(f"env: {inner['env_steps'] / wall:.0f} env steps/s, {inner['decisions'] / wall:.0f} decisions/s; "
          f"SUMO's start and close {inner['lifecycle_s']:.2f} s, simulationStep {inner['sumo_s']:.2f} s")
    print(f"env ÷ simulationStep (start and close left out): {own / inner['sumo_s']:.2f}; "
          f"with them: {wall / (inner['sumo_s'] + inner['lifecycle_s']):.2f}")


if __name__ == "__main__":
    main()
