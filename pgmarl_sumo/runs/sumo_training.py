"""Training in SUMO: rounds of rollouts in worker processes, learned from in episode order."""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pgmarl_sumo.core.jobkeys import JobFailed
from pgmarl_sumo.core.qtable import QTable
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.learn import BATCH, LOG_COLUMNS, Transitions, episode_seeds, learn, rollout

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


def train_in_sumo(cfg: RunConfig, *, yielding: bool = False, workers: int = 0, progress: bool = True,
                  batch: int = BATCH) -> tuple[np.ndarray, pd.DataFrame]:
    """Train ``cfg.q`` on SUMO rollouts of ``cfg``'s scenario; returns ``(q, train_log)`` (one row per
    episode: :data:`LOG_COLUMNS`)."""
    qc = cfg.q
    table = QTable.zeros(cfg.fleet, qc)
    q, tables = table.q, table.agent_tables(cfg.fleet)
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
    from pgmarl_sumo.core.policy_file import save_policy

    start = time.perf_counter()
    q, log = train_in_sumo(cfg, yielding=yielding, workers=cfg.workers, progress=progress)
    rule = "the yielding rule" if yielding else "learned yielding"
    # the rewards as paid in SUMO: its shaping is sumo_shaping's, not the grid's
    save_policy(out_file, QTable(q, cfg.q), replace(cfg.rewards, shaping=cfg.sumo_shaping),
                f"{cfg.scenario} (in SUMO, {rule})")
    log.attrs["train_s"] = time.perf_counter() - start
    return log
