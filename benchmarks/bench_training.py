"""Training speed of PG-MARL: the compiled kernel against the pure-Python reference, same results.

On the paper grid (:data:`pgmarl_sumo.grid.maps.PAPER_MAP`, 3 agents, 6 tasks, step
cap 200), the paper's Q-learning settings, all seeded:

1. ``env``: the bare environment loop, random actions (agents without a target
   stay), ``FleetEnv.step`` only, no learning: the cost of the world alone;
2. ``python``: :func:`pgmarl_sumo.grid.training.train_python`, the readable
   reference (``FleetEnv`` and the numpy helpers);
3. ``compiled per episode``: :func:`~pgmarl_sumo.grid.training.train` with a plain
   sampler callable (the sampler runs in Python, each episode in the kernel);
4. ``compiled``: ``train`` with a :class:`~pgmarl_sumo.grid.training.PoolSampler`
   (the same draws; the whole training in compiled code): what ``paper`` and
   ``ablate`` run.

Rows 2-4 must give the same Q-tables and train log, or the script exits 1.
Compilation is measured apart, in fresh interpreters on an empty numba cache
(``compile``) and then on the cache that run filled (``cache load``): the time
of the first 2-episode training after the imports. Then, optionally,
execution: ``greedy``, ``hungarian-bfs`` and ``pgmarl`` (the trained policy) on
``--tests`` sampled scenarios, through :func:`pgmarl_sumo.grid.episode.run_episode`
(the compiled kernel) and :func:`~pgmarl_sumo.grid.episode.run_episode_python` (the
reference) episode by episode, seconds per decision; the records must be
identical, or the script exits 1.

Each training row is the best of its repeats (interleaved); results must be
identical across repeats. Execution runs once. Times are CPU seconds of this
process unless ``--clock wall``.

    python benchmarks/bench_training.py [--episodes 2500] [--repeats 5] [--python-repeats 1]
                                        [--tests 50] [--seed 0] [--clock cpu|wall]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from pgmarl_sumo.core.qtable import QConfig
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import N_ACTIONS, STAY
from pgmarl_sumo.grid.episode import run_episode, run_episode_python
from pgmarl_sumo.grid.fleet import FleetEnv
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap, sample_scenario
from pgmarl_sumo.grid.strategies import QPolicy, make_strategy
from pgmarl_sumo.grid.training import PoolSampler, train, train_python

N_AGENTS, N_TASKS, MAX_STEPS = 3, 6, 200
STRATEGIES = ("greedy", "hungarian-bfs", "pgmarl")
FIRST_CALL = """
import time
import numpy as np
from pgmarl_sumo.grid.maps import PAPER_MAP, GridMap
from pgmarl_sumo.grid.training import PoolSampler, QConfig, train
from pgmarl_sumo.core.rewards import RewardConfig
grid = GridMap(PAPER_MAP)
start = time.perf_counter()
train(PoolSampler.largest_component(grid.topology, 3, 6), 3, QConfig(episodes=2), RewardConfig(),
      np.random.default_rng(0), progress=False)
print(time.perf_counter() - start)
"""


def make_sampler(grid: GridMap):
    def sampler(rng: np.random.Generator):
        s = sample_scenario(grid, N_AGENTS, N_TASKS, rng)
        return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

    return sampler


def bare_env(sampler, episodes: int, seed: int, clock) -> tuple[float, int]:
    """Random-action FleetEnv loop; returns (seconds, env steps)."""
    rng = np.random.default_rng(seed)
    start = clock()
    steps = 0
    for _ in range(episodes):
        topology, agents, tasks = sampler(rng)
        env = FleetEnv(topology, max_steps=MAX_STEPS)
        env.reset(agents, tasks)
        while not env.finished and not env.truncated:
            acts = rng.integers(0, N_ACTIONS, N_AGENTS)
            env.step(np.where(env.targets >= 0, acts, STAY))
        steps += env.t
    return clock() - start, steps


def training(train_fn, sampler, episodes: int, seed: int, clock):
    """One training run; returns (seconds, q, train_log)."""
    start = clock()
    q, log = train_fn(sampler, N_AGENTS, QConfig(episodes=episodes), RewardConfig(),
                      np.random.default_rng(seed), progress=False)
    return clock() - start, q, log


def first_call_seconds(cache_dir: str) -> float:
    """Wall seconds of a first 2-episode compiled training in a fresh interpreter."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def execution(policy: QPolicy, scenarios, seeds, grid: GridMap, clock) -> dict[str, dict] | str:
    """Per strategy and path (``compiled``: ``run_episode``; ``python``: ``run_episode_python``):
    seconds, decisions, mean makespan and successes over the test scenarios, the paths
    interleaved episode by episode; an error message if their records differ."""
    out: dict[str, dict] = {}
    paths = {"compiled": run_episode, "python": run_episode_python}
    for name in STRATEGIES:
        strategy = make_strategy(name, policy)
        totals = {path: [0.0, 0, 0, 0] for path in paths}
        for s, seed in zip(scenarios, seeds, strict=True):
            recs = {}
            for path, run in paths.items():
                t0 = clock()
                recs[path] = rec = run(strategy, grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks),
                                       np.random.default_rng(seed), MAX_STEPS)
                sec = clock() - t0
                for i, v in enumerate((sec, rec.decisions, rec.makespan, rec.success)):
                    totals[path][i] += v
            a, b = recs.values()
            if not (a.metrics() | {"exec_s": 0} == b.metrics() | {"exec_s": 0}
                    and all(np.array_equal(getattr(a, f), getattr(b, f))
                            for f in ("positions", "actions", "targets"))):
                return f"{name}: the compiled and python episodes differ"
        out[name] = {path: (sec, dec, makespan / len(scenarios), success)
                     for path, (sec, dec, makespan, success) in totals.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=2500, help="training episodes (default 2500)")
    p.add_argument("--repeats", type=int, default=5,
                   help="runs of the compiled rows, best kept (default 5)")
    p.add_argument("--python-repeats", type=int, default=1,
                   help="runs of the env and pure-Python rows (default 1)")
    p.add_argument("--tests", type=int, default=50,
                   help="execution scenarios; 0 skips execution (default 50)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="cpu: CPU seconds of this process, robust on a shared machine; wall: elapsed "
                        "(default cpu)")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.tests < 0 or args.repeats < 1 or args.python_repeats < 1:
        p.error("--episodes and the repeats must be positive, --tests not negative")
    clock = time.process_time if args.clock == "cpu" else time.perf_counter

    grid = GridMap(PAPER_MAP)
    sampler = make_sampler(grid)
    pool_sampler = PoolSampler.largest_component(grid.topology, N_AGENTS, N_TASKS)
    seq_train, seq_tests, seq_eval = np.random.SeedSequence(args.seed).spawn(3)
    seed = int(seq_train.generate_state(1)[0])

    with tempfile.TemporaryDirectory() as cache:
        compile_s, load_s = first_call_seconds(cache), first_call_seconds(cache)
    # warm-up in this process (imports, cache load); not measured
    bare_env(sampler, 2, seed, clock)
    training(train, pool_sampler, 2, seed, clock)
    training(train, sampler, 2, seed, clock)
    warm = sample_scenario(grid, N_AGENTS, N_TASKS, np.random.default_rng(0))
    run_episode(make_strategy("greedy"), grid.topology, grid.nodes(warm.agents), grid.nodes(warm.tasks),
                np.random.default_rng(0), 1)

    rows = {"env (random, no learning)": None, "python (reference)": (train_python, sampler),
            "compiled per episode": (train, sampler), "compiled": (train, pool_sampler)}
    best: dict[str, tuple[float, int]] = {}
    ref = None
    for rep in range(max(args.repeats, args.python_repeats)):
        for name, run in rows.items():
            if rep >= (args.repeats if name.startswith("compiled") else args.python_repeats):
                continue
            if run is None:
                sec, steps = bare_env(sampler, args.episodes, seed, clock)
            else:
                sec, q, log = training(*run, args.episodes, seed, clock)
                steps = int(log.makespan.sum())
                if ref is None:
                    ref = (q, log)
                elif not (np.array_equal(q, ref[0]) and log.equals(ref[1])):
                    print(f"error: {name}: Q-tables or train log differ from the reference path",
                          file=sys.stderr)
                    return 1
            if name in best and steps != best[name][1]:
                print(f"error: {name}: results differ between repeats", file=sys.stderr)
                return 1
            if name not in best or sec < best[name][0]:
                best[name] = (sec, steps)

    e = args.episodes
    fast = best["compiled"][0]
    print(f"paper grid 10x10, {N_AGENTS} agents, {N_TASKS} tasks, cap {MAX_STEPS}; {e} episodes, "
          f"seed {args.seed}; best of {args.repeats} (env and python rows: {args.python_repeats}), "
          f"{args.clock} seconds")
    print()
    print(f"{'run':<26} {'seconds':>8} {'env steps':>10} {'us/step':>8} {'episodes/s':>10} "
          f"{'x compiled':>10}")
    for name, (sec, steps) in best.items():
        print(f"{name:<26} {sec:8.3f} {steps:10d} {sec / steps * 1e6:8.2f} {e / sec:10.0f} "
              f"{sec / fast:10.1f}")
    print("Q-tables and train logs of the python, compiled per episode and compiled runs: identical")
    print(f"compile (fresh interpreter, empty numba cache): {compile_s:.2f} s wall; "
          f"cache load (same, cache filled): {load_s:.2f} s wall")
    print(f"python / compiled: {best['python (reference)'][0] / fast:.0f}x")

    if args.tests:
        test_rng = np.random.default_rng(seq_tests)
        scenarios = [sample_scenario(grid, N_AGENTS, N_TASKS, test_rng) for _ in range(args.tests)]
        policy = QPolicy(ref[0], QConfig(episodes=e))
        out = execution(policy, scenarios, seq_eval.spawn(args.tests), grid, clock)
        if isinstance(out, str):
            print(f"error: {out}", file=sys.stderr)
            return 1
        print()
        print(f"execution on {args.tests} sampled scenarios (the trained policy): run_episode (compiled) "
              "and run_episode_python, interleaved; identical records")
        print(f"{'strategy':<15} {'path':<9} {'seconds':>8} {'decisions':>9} {'us/decision':>11} "
              f"{'x compiled':>10} {'makespan':>8} {'solved':>6}")
        for name in STRATEGIES:
            fast = out[name]["compiled"][0]
            for path, (sec, dec, makespan, success) in out[name].items():
                print(f"{name:<15} {path:<9} {sec:8.3f} {dec:9d} {sec / dec * 1e6:11.2f} "
                      f"{sec / fast:10.1f} {makespan:8.1f} {success:3d}/{args.tests}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
