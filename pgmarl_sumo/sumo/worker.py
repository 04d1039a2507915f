"""The worker's entry point: run one job in this process, never raise.

A worker process runs job after job (:mod:`pgmarl_sumo.executor`); the
network of a scenario is read once per process and each job drives a copy.
"""

from __future__ import annotations

import copy
import functools
import time
import traceback
from pathlib import Path

from pgmarl_sumo.sumo.adapter import SumoNetwork, load_network, net_file_of
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.outputs import read_outputs
from pgmarl_sumo.sumo.taxi import TaxiEpisode

#: strategies SUMO drives itself, by the episode class that runs them
EXTERNAL = {"sumo-taxi": TaxiEpisode}


@functools.lru_cache(maxsize=4)
def _read_network(sumocfg: str, vclass: str, stamp: tuple[int, int]) -> SumoNetwork:
    return load_network(sumocfg, vclass=vclass)


def network(job: Job) -> SumoNetwork:
    """A fresh copy of the job's network (an episode closes arcs on it), read once per process while the
    net file stays as it was."""
    stat = net_file_of(job.sumocfg).stat()
    return copy.deepcopy(_read_network(job.sumocfg, job.vclass, (stat.st_mtime_ns, stat.st_size)))


def run_job(job: Job) -> dict:
    """Run one job (libsumo: one simulation per process); a failure comes back as ``{"error": ...}``."""
    start = time.perf_counter()
    keys = {"strategy": job.strategy, "episode": job.episode, "seed": job.seed}
    out = Path(job.out_dir).resolve()
    link = job.sumo_dir if job.sumo_dir != out else None  # a colon-free name for SUMO's outputs
    try:
        out.mkdir(parents=True, exist_ok=True)
        if link is not None:
            link.unlink(missing_ok=True)
            link.symlink_to(out, target_is_directory=True)
        result = EXTERNAL.get(job.strategy, ControlledEpisode)(job, network=network(job)).run()
        result.update(read_outputs(job.sumo_dir))
    except Exception as exc:  # one failed episode must not lose the others
        return {**keys, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(),
                "compute_s": time.perf_counter() - start}
    finally:
        if link is not None:
            link.unlink(missing_ok=True)
    return {**keys, **result, "error": ""}
