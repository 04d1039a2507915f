"""Training in SUMO: rounds of rollouts on the executor's workers, learned from in episode order.

Episodes go in rounds of ``batch``: every episode of a round acts on the table as
it was at the round's start, and their transitions update it in episode order, so
a seed gives the same table with any number of workers. Rollouts run on one
:class:`~pgmarl_sumo.runs.executor.WorkerPool` for the whole training, each worker
keeping one :class:`~pgmarl_sumo.sumo.env.SumoFleetEnv` that every reset restarts.
A rollout whose worker dies (libsumo can crash) runs once more in a fresh worker
from the same snapshot and seed, so the table is the one an undisturbed run gives;
an episode that fails again is left out and logged (``error``), and only a round
that loses every episode ends the training with
:class:`~pgmarl_sumo.core.jobkeys.JobFailed`.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pgmarl_sumo.core.jobkeys import JobFailed
from pgmarl_sumo.core.qtable import QTable
from pgmarl_sumo.runs.executor import WorkerPool, open_work, remove_work
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.job import default_job_timeout
from pgmarl_sumo.sumo.learn import BATCH, LOG_COLUMNS, Transitions, episode_seeds, learn, rollout


@dataclass(frozen=True, eq=False)
class Rollout:
    """One training episode as a job: the env's settings, the table snapshot it acts on, ε and its seed."""

    cfg: RunConfig
    yielding: bool
    q: np.ndarray
    tables: np.ndarray
    eps: float
    seed: int


#: this worker's env and the settings it was made with (libsumo: one simulation per process)
_ENV: tuple[RunConfig, bool, object] | None = None


def run_rollout(job: Rollout) -> dict:
    """The job function: one rollout on this worker's env, made on its first job and kept."""
    global _ENV
    from pgmarl_sumo.sumo.env import SumoFleetEnv

    if _ENV is None or _ENV[:2] != (job.cfg, job.yielding):
        if _ENV is not None:
            _ENV[2].close()
        _ENV = None
        _ENV = (job.cfg, job.yielding, SumoFleetEnv(job.cfg, yielding=job.yielding))
    return rollout(_ENV[2], job.q, job.tables, job.eps, job.seed).result()


def train_in_sumo(cfg: RunConfig, *, yielding: bool = False, workers: int = 0, progress: bool = True,
                  batch: int = BATCH, job_timeout: float | None = None) -> tuple[np.ndarray, pd.DataFrame]:
    """Train ``cfg.q`` on SUMO rollouts of ``cfg``'s scenario; returns ``(q, train_log)`` (one row per
    episode: :data:`~pgmarl_sumo.sumo.learn.LOG_COLUMNS`). A rollout that makes no progress for
    ``job_timeout`` seconds (None: :func:`~pgmarl_sumo.sumo.job.default_job_timeout`) counts as one
    whose worker died."""
    qc = cfg.q
    table = QTable.zeros(cfg.fleet, qc)
    q, tables = table.q, table.agent_tables(cfg.fleet)
    seeds = episode_seeds(cfg.seed, qc.episodes)
    log = []
    work = open_work(Path(tempfile.mkdtemp(prefix="pgmarl-sumo-training-")), resume=False)
    try:
        with WorkerPool(min(workers or os.cpu_count() or 1, batch, qc.episodes)) as pool, \
                tqdm(total=qc.episodes, desc="training in SUMO", disable=not progress, leave=False) as bar:
            for lo in range(0, qc.episodes, batch):
                round_ = range(lo, min(lo + batch, qc.episodes))
                snapshot = q.copy()
                jobs = [Rollout(cfg, yielding, snapshot, tables, qc.epsilon(i), seeds[i]) for i in round_]
                results = pool.run(run_rollout, jobs, [f"rollout-{i}" for i in round_], work, retries=1,
                                   job_timeout=job_timeout or default_job_timeout(cfg.horizon_s))
                lost = []
                for i, result in zip(round_, results, strict=True):
                    if result.get("error"):
                        lost.append(i)
                        log.append((i, qc.epsilon(i), 0, 0, 0, np.nan, np.nan, False, result["error"]))
                        continue
                    tr = Transitions.from_result(result)
                    learn(q, tables, tr, qc.learning_rate(i), qc.gamma)
                    log.append((i, qc.epsilon(i), int(tr.agents.size), tr.record["tasks_done"],
                                tr.record["conflicts"], tr.record["makespan_s"], float(tr.rewards.sum()),
                                bool(tr.record["success"]), ""))
                bar.update(len(round_))
                if len(lost) == len(round_):
                    raise JobFailed(f"training in SUMO: every rollout of episodes {lo}-{round_.stop - 1} "
                                    f"failed (episode {lo}: {log[-len(round_)][-1]})")
                if lost:
                    print(f"pgmarl-sumo: training in SUMO: episode(s) {', '.join(map(str, lost))} failed "
                          "twice (a SUMO crash, or an error); trained without them", file=sys.stderr)
    finally:
        remove_work(work)
    return q, pd.DataFrame(log, columns=list(LOG_COLUMNS))


def train_policy_in_sumo(cfg: RunConfig, out_file: Path, *, yielding: bool = False, progress: bool = True,
                         job_timeout: float | None = None) -> pd.DataFrame:
    """Train in SUMO and write the policy file; returns the training log."""
    from pgmarl_sumo.core.policy_file import save_policy

    start = time.perf_counter()
    q, log = train_in_sumo(cfg, yielding=yielding, workers=cfg.workers, progress=progress,
                           job_timeout=job_timeout)
    rule = "the yielding rule" if yielding else "learned yielding"
    # the rewards as paid in SUMO: its shaping is sumo_shaping's, not the grid's
    save_policy(out_file, QTable(q, cfg.q), replace(cfg.rewards, shaping=cfg.sumo_shaping),
                f"{cfg.scenario} (in SUMO, {rule})")
    log.attrs["train_s"] = time.perf_counter() - start
    return log
