"""Tabular Q-learning on :class:`~pgmarl_sumo.sumo.env.SumoFleetEnv` rollouts (``train --in-sumo``).

The learner is the grid's (:func:`pgmarl_sumo.qlearning.q_update`, the same
:class:`~pgmarl_sumo.qlearning.QConfig` schedules and table layout): one
transition per agent decision, from the PG-MARL state index at one junction
to the next, its reward every term paid in between, γ applied per decision.
A service ending cuts the bootstrap (the agent's sub-task is over), as does
the episode ending before the horizon or the vehicle leaving the simulation;
a decision still open at the horizon is not learned from. Actions are
ε-greedy over all five, as on the grid: a move that cannot be driven means
the broadcast hop, in training as when the table drives ``run``.

Rollouts run in worker processes (libsumo: one simulation per process), each
worker keeping one env that every reset restarts. Episodes go in rounds of
``batch``: all episodes of a round act on the table as it was at the round's
start, and their transitions update it in episode order, so a seed gives the
same table with any number of workers. When a worker dies (libsumo can
crash), the round's missing episodes run again one at a time, each in a fresh
worker, from the same table snapshot and seeds: the table is the one an
undisturbed run gives, unless an episode kills its worker again — then it is
left out and logged (``error``), and only a round that loses every episode
ends the training with :class:`~pgmarl_sumo.executor.JobFailed` (the pool
never hangs on it). A worker ends itself within a second once the process
that trains is gone, however it was stopped.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pgmarl_sumo.executor import JobFailed
from pgmarl_sumo.qlearning import _tables, greedy_action, q_update
from pgmarl_sumo.sumo.plan import RunConfig
from pgmarl_sumo.topology import N_ACTIONS

#: episodes per round (they act on the same table); fixed, so results do not depend on the workers
BATCH = 4
LOG_COLUMNS = ("episode", "epsilon", "decisions", "tasks_done", "conflicts", "makespan_s", "return",
               "success", "error")


@dataclass(frozen=True)
class Transitions:
    """One rollout's transitions in time order (one per agent decision) and its episode record."""

    agents: np.ndarray
    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_states: np.ndarray
    terminal: np.ndarray
    record: dict


def rollout(env, q: np.ndarray, tables: np.ndarray, eps: float, seed: int) -> Transitions:
    """One ε-greedy episode of ``env`` on tables ``q`` (agent i uses ``q[tables[i]]``)."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    rows: list[tuple] = []
    open_: dict[str, list] = {}  # agent -> [state, action, reward so far]
    while True:
        actions = {}
        for agent in env.agents:
            if not infos[agent]["acting"]:
                continue
            v, s = env.possible_agents.index(agent), int(obs[agent][0])
            if agent in open_:
                rows.append((v, *open_.pop(agent), s, False))
            a = int(rng.integers(N_ACTIONS)) if rng.random() < eps else \
                greedy_action(q[tables[v], s], rng)
            actions[agent] = a
            open_[agent] = [s, a, 0.0]
        if not env.agents:
            break
        obs, rewards, terms, truncs, infos = env.step(actions)
        for agent, r in rewards.items():
            if agent not in open_:
                continue
            open_[agent][2] += r
            if infos[agent]["subtask_done"] or terms[agent]:
                s, a, ret = open_.pop(agent)
                rows.append((env.possible_agents.index(agent), s, a, ret, s, True))
            elif truncs[agent]:
                del open_[agent]
    cols = list(zip(*rows, strict=True)) if rows else [()] * 6
    arr = [np.array(c, dtype=dt) for c, dt in zip(cols, (np.int64, np.int64, np.int64, float, np.int64, bool),
                                                   strict=True)]
    keep = ("tasks_done", "conflicts", "makespan_s", "success", "decisions")
    return Transitions(*arr, record={k: env.result[k] for k in keep})


def learn(q: np.ndarray, tables: np.ndarray, tr: Transitions, alpha: float, gamma: float) -> None:
    """Apply a rollout's transitions to ``q`` in time order (in place)."""
    for i in range(tr.agents.size):
        sl = slice(i, i + 1)
        q_update(q, tables[tr.agents[sl]], tr.states[sl], tr.actions[sl], tr.rewards[sl], tr.next_states[sl],
                 tr.terminal[sl], alpha, gamma)


_ENV = None


def _init_worker(cfg: RunConfig, yielding: bool, parent: int) -> None:
    global _ENV
    from pgmarl_sumo.sumo.env import SumoFleetEnv

    threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()
    _ENV = SumoFleetEnv(cfg, yielding=yielding)


def _exit_with(parent: int) -> None:
    """End this worker once the process that started it is gone (killed, or stopped by a signal sent to it
    alone), so no rollout outlives its training."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _rollout_job(q: np.ndarray, tables: np.ndarray, eps: float, seed: int) -> Transitions:
    return rollout(_ENV, q, tables, eps, seed)


def episode_seeds(seed: int, n: int, stream: int = 2) -> list[int]:
    """The env seeds of ``n`` episodes drawn from ``stream`` of ``seed``: stream 2 is what training in
    SUMO rolls out, so another stream gives episodes training never sees."""
    return [int(np.random.default_rng(c).integers(0, 2**31 - 1))
            for c in np.random.SeedSequence([seed, stream]).spawn(n)]


def train_in_sumo(cfg: RunConfig, *, yielding: bool = False, workers: int = 0, progress: bool = True,
                  batch: int = BATCH) -> tuple[np.ndarray, pd.DataFrame]:
    """Train ``cfg.q`` on SUMO rollouts of ``cfg``'s scenario; returns ``(q, train_log)`` (one row per
    episode: :data:`LOG_COLUMNS`)."""
    qc = cfg.q
    tables, q = _tables(cfg.fleet, qc)
    seeds = episode_seeds(cfg.seed, qc.episodes)
    n_workers = max(1, min(workers or os.cpu_count() or 1, batch, qc.episodes))
    log = []

    def new_pool(n: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                   initargs=(cfg, yielding, os.getpid()))

    def record(i: int, tr: Transitions | None) -> None:
        """Learn from episode i (in episode order) and log it; None: its worker died."""
        if tr is None:
            log.append((i, qc.epsilon(i), 0, 0, 0, np.nan, np.nan, False, "rollout worker died"))
            return
        learn(q, tables, tr, qc.learning_rate(i), qc.gamma)
        log.append((i, qc.epsilon(i), int(tr.agents.size), tr.record["tasks_done"], tr.record["conflicts"],
                    tr.record["makespan_s"], float(tr.rewards.sum()), bool(tr.record["success"]), ""))

    pool = new_pool(n_workers)
    try:
        with tqdm(total=qc.episodes, desc="training in SUMO", disable=not progress, leave=False) as bar:
            for lo in range(0, qc.episodes, batch):
                round_ = range(lo, min(lo + batch, qc.episodes))
                snapshot, done = q.copy(), lo
                args = {i: (snapshot, tables, qc.epsilon(i), seeds[i]) for i in round_}
                futures = [pool.submit(_rollout_job, *args[i]) for i in round_]
                try:
                    for fut in futures:
                        record(done, fut.result())
                        done += 1
                        bar.update()
                except BrokenProcessPool:
                    # a worker died (libsumo can crash): the round's other episodes one at a time, each in
                    # a fresh worker, from the same snapshot, so only an episode that kills its worker
                    # again is lost
                    pool.shutdown(wait=False, cancel_futures=True)
                    lost = []
                    for i in range(done, round_.stop):
                        alone = new_pool(1)
                        try:
                            tr = alone.submit(_rollout_job, *args[i]).result()
                        except BrokenProcessPool:
                            tr = None
                            lost.append(i)
                        finally:
                            alone.shutdown(wait=False, cancel_futures=True)
                        record(i, tr)
                        bar.update()
                    if len(lost) == len(round_):
                        raise JobFailed(f"training in SUMO: a rollout worker died in every episode of "
                                        f"{lo}-{round_.stop - 1}") from None
                    if lost:
                        print(f"pgmarl-sumo: training in SUMO: episode(s) {', '.join(map(str, lost))} "
                              "killed their worker (a SUMO crash) twice; trained without them",
                              file=sys.stderr)
                    pool = new_pool(n_workers)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    return q, pd.DataFrame(log, columns=list(LOG_COLUMNS))


def train_policy_in_sumo(cfg: RunConfig, out_file: Path, *, yielding: bool = False, progress: bool = True
                         ) -> pd.DataFrame:
    """Train in SUMO and write the policy file; returns the training log."""
    from pgmarl_sumo.policies import QPolicy
    from pgmarl_sumo.policy_file import save_policy

    start = time.perf_counter()
    q, log = train_in_sumo(cfg, yielding=yielding, workers=cfg.workers, progress=progress)
    rule = "the yielding rule" if yielding else "learned yielding"
    # the rewards as paid in SUMO: its shaping is sumo_shaping's, not the grid's
    save_policy(out_file, QPolicy(q, cfg.q), replace(cfg.rewards, shaping=cfg.sumo_shaping),
                f"{cfg.scenario} (in SUMO, {rule})")
    log.attrs["train_s"] = time.perf_counter() - start
    return log
