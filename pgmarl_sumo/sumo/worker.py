"""The worker's entry point: run one job in this process, never raise.

A worker process runs job after job (:mod:`pgmarl_sumo.runs.executor`); the
network of a scenario is read once per process
(:func:`~pgmarl_sumo.sumo.adapter.load_network`) and each job drives a copy.
"""

from __future__ import annotations

import time
import traceback
from pathlib import Path

from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.sim_outputs import read_outputs
from pgmarl_sumo.sumo.taxi import TaxiEpisode

#: strategies SUMO drives itself, by the episode class that runs them
EXTERNAL = {"sumo-taxi": TaxiEpisode}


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
        result = EXTERNAL.get(job.strategy, ControlledEpisode)(job).run()
        result.update(read_outputs(job.sumo_dir))
    except Exception as exc:  # one failed episode must not lose the others
        return {**keys, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(),
                "compute_s": time.perf_counter() - start}
    finally:
        if link is not None:
            link.unlink(missing_ok=True)
    return {**keys, **result, "error": ""}
