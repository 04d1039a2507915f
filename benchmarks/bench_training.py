"""Training throughput of PG-MARL and execution cost per decision of the grid strategies.

On the paper grid (:data:`pgmarl_sumo.grid.PAPER_MAP`, 3 agents, 6 tasks, step
cap 200), all seeded:

1. ``env``: the bare environment loop, random actions (agents without a target
   stay), ``FleetEnv.step`` only, no learning, on the training scenarios of
   ``train`` (same sampler, same seed): the baseline;
2. ``train``: :func:`pgmarl_sumo.qlearning.train` with the paper's settings for
   ``--episodes`` episodes: env steps/s, episodes/s and the learning overhead
   (seconds per env step of ``train`` / those of ``env``);
3. execution: :func:`pgmarl_sumo.episode.run_episode` of ``greedy``,
   ``hungarian-bfs`` and ``pgmarl`` (the policy from 2) on ``--tests`` sampled
   scenarios (the same scenarios and tie-breaking seeds for each strategy):
   seconds per decision and their ratios.

Each measurement is the best of ``--repeats`` (interleaved); results must be
identical across repeats or the script exits 1. Random-action episodes mostly
run to the cap, learned ones get shorter, so compare per env step, not per
episode.

    python benchmarks/bench_training.py [--episodes 500] [--tests 50] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from pgmarl_sumo.episode import run_episode
from pgmarl_sumo.fleet import FleetEnv
from pgmarl_sumo.grid import PAPER_MAP, GridMap, sample_scenario
from pgmarl_sumo.policies import QPolicy, make_strategy
from pgmarl_sumo.qlearning import QConfig, train
from pgmarl_sumo.rewards import RewardConfig
from pgmarl_sumo.topology import N_ACTIONS, STAY

N_AGENTS, N_TASKS, MAX_STEPS = 3, 6, 200
STRATEGIES = ("greedy", "hungarian-bfs", "pgmarl")


def make_sampler(grid: GridMap):
    def sampler(rng: np.random.Generator):
        s = sample_scenario(grid, N_AGENTS, N_TASKS, rng)
        return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

    return sampler


def bare_env(sampler, episodes: int, seed: int, clock) -> tuple[float, int, int]:
    """Random-action FleetEnv loop; returns (seconds, env steps, tasks done)."""
    rng = np.random.default_rng(seed)
    start = clock()
    steps = done = 0
    for _ in range(episodes):
        topology, agents, tasks = sampler(rng)
        env = FleetEnv(topology, max_steps=MAX_STEPS)
        env.reset(agents, tasks)
        while not env.finished and not env.truncated:
            acts = rng.integers(0, N_ACTIONS, N_AGENTS)
            env.step(np.where(env.targets >= 0, acts, STAY))
        steps += env.t
        done += int((~env.remaining).sum())
    return clock() - start, steps, done


def training(sampler, episodes: int, seed: int, clock):
    """One ``train`` run; returns (seconds, env steps, q, successes)."""
    cfg = QConfig(episodes=episodes)
    start = clock()
    q, log = train(sampler, N_AGENTS, cfg, RewardConfig(), np.random.default_rng(seed), progress=False)
    sec = clock() - start
    return sec, int(log.makespan.sum()), q, int(log.success.sum())


def execution(policy: QPolicy, scenarios, seeds, grid: GridMap, clock) -> dict[str, tuple]:
    """Per strategy: (seconds, decisions, mean makespan, successes) over the test scenarios."""
    out = {}
    for name in STRATEGIES:
        strategy = make_strategy(name, policy)
        sec, decisions, makespan, success = 0.0, 0, 0, 0
        for s, seed in zip(scenarios, seeds, strict=True):
            agents, tasks = grid.nodes(s.agents), grid.nodes(s.tasks)
            rng = np.random.default_rng(seed)
            t0 = clock()
            rec = run_episode(strategy, grid.topology, agents, tasks, rng, MAX_STEPS)
            sec += clock() - t0
            decisions += rec.decisions
            makespan += rec.makespan
            success += rec.success
        out[name] = (sec, decisions, makespan / len(scenarios), success)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=500, help="training episodes (default 500)")
    p.add_argument("--tests", type=int, default=50, help="execution scenarios (default 50)")
    p.add_argument("--repeats", type=int, default=3, help="runs per measurement, best kept (default 3)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="cpu: CPU seconds of this process, robust on a shared machine; wall: elapsed "
                        "(default cpu)")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.tests < 1 or args.repeats < 1:
        p.error("--episodes, --tests and --repeats must be positive")
    clock = time.process_time if args.clock == "cpu" else time.perf_counter

    grid = GridMap(PAPER_MAP)
    sampler = make_sampler(grid)
    seq_train, seq_tests, seq_eval = np.random.SeedSequence(args.seed).spawn(3)
    train_seed = int(seq_train.generate_state(1)[0])
    test_rng = np.random.default_rng(seq_tests)
    scenarios = [sample_scenario(grid, N_AGENTS, N_TASKS, test_rng) for _ in range(args.tests)]
    eval_seeds = seq_eval.spawn(args.tests)

    # warm-up (imports, first-call costs); not measured
    bare_env(sampler, 2, train_seed, clock)
    training(sampler, 2, train_seed, clock)

    best: dict[str, tuple] = {}

    def keep(name: str, out: tuple) -> bool:
        if name in best and out[1:] != best[name][1:]:
            print(f"error: {name}: results differ between repeats", file=sys.stderr)
            return False
        if name not in best or out[0] < best[name][0]:
            best[name] = out
        return True

    q = None
    for _ in range(args.repeats):
        ok = keep("env", bare_env(sampler, args.episodes, train_seed, clock))
        sec, steps, q_run, success = training(sampler, args.episodes, train_seed, clock)
        if q is not None and not np.array_equal(q, q_run):
            print("error: train: Q-tables differ between repeats", file=sys.stderr)
            return 1
        q = q_run
        ok &= keep("train", (sec, steps, success))
        for name, out in execution(QPolicy(q, QConfig(episodes=args.episodes)), scenarios, eval_seeds,
                                   grid, clock).items():
            ok &= keep(name, out)
        if not ok:
            return 1

    e = args.episodes
    env_s, env_steps, _ = best["env"]
    tr_s, tr_steps, tr_success = best["train"]
    env_per, tr_per = env_s / env_steps, tr_s / tr_steps
    print(f"paper grid 10x10, {N_AGENTS} agents, {N_TASKS} tasks, cap {MAX_STEPS}; {e} episodes, "
          f"seed {args.seed}; best of {args.repeats}, {args.clock} seconds")
    print()
    print(f"{'run':<26} {'seconds':>8} {'env steps':>10} {'steps/s':>9} {'episodes/s':>10} "
          f"{'us/step':>8} {'x env':>6}")
    print(f"{'env (random, no learning)':<26} {env_s:8.3f} {env_steps:10d} {env_steps / env_s:9.0f} "
          f"{e / env_s:10.1f} {env_per * 1e6:8.1f} {1.0:6.2f}")
    print(f"{'train (Q-learning)':<26} {tr_s:8.3f} {tr_steps:10d} {tr_steps / tr_s:9.0f} "
          f"{e / tr_s:10.1f} {tr_per * 1e6:8.1f} {tr_per / env_per:6.2f}")
    print(f"learning overhead per env step: {tr_per / env_per:.2f}x the bare env "
          f"(training episodes solved: {tr_success}/{e})")
    print()
    greedy_per = best["greedy"][0] / best["greedy"][1]
    print(f"execution on {args.tests} sampled scenarios (run_episode, policy from the run above)")
    print(f"{'strategy':<15} {'seconds':>8} {'decisions':>9} {'us/decision':>11} {'x greedy':>8} "
          f"{'makespan':>8} {'solved':>6}")
    for name in STRATEGIES:
        sec, dec, makespan, success = best[name]
        print(f"{name:<15} {sec:8.3f} {dec:9d} {sec / dec * 1e6:11.1f} {sec / dec / greedy_per:8.2f} "
              f"{makespan:8.1f} {success:3d}/{args.tests}")
    pg, hb = (best[n][0] / best[n][1] for n in ("pgmarl", "hungarian-bfs"))
    print(f"pgmarl / hungarian-bfs per decision: {pg / hb:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
