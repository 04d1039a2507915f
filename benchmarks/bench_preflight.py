"""Pre-flight latency: the ``sumo`` binary (as :mod:`pgmarl_sumo.sumo.preflight`) vs libsumo in a
spawned process.

Both load the same scenario with every route read at once (``--route-steps 0``), read its begin
time and step length, and simulate two steps. ``binary`` is :func:`check_scenario` (two ``sumo``
runs: ``--save-configuration``, then the load); ``libsumo`` starts a spawned process (libsumo
holds one simulation per process, so the parent must stay clean), imports libsumo there, loads,
reads ``simulation.getOption("begin")`` and ``getDeltaT()``, steps twice and returns. Times are
wall seconds from call to result, best of ``--repeats``, the two interleaved, with
``check_scenario``'s in-process cache cleared before each ``binary`` call; ``cached`` is a second
call with the same options (the cache's answer). The script exits 1 if the two disagree on begin or
step length.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

from pgmarl_sumo.sumo import preflight
from pgmarl_sumo.sumo.preflight import LOAD_ARGS, check_scenario


def _probe(cfg: str, queue) -> None:
    import libsumo

    libsumo.start(["sumo", "-c", cfg, *LOAD_ARGS, "--duration-log.statistics", "false", "--end", "2"])
    queue.put((float(libsumo.simulation.getOption("begin")), libsumo.simulation.getDeltaT()))
    libsumo.simulationStep()
    libsumo.simulationStep()
    libsumo.close()


def libsumo_preflight(cfg: Path) -> tuple[float, float]:
    """(begin, step length) read by libsumo in a spawned process."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_probe, args=(str(cfg), queue))
    proc.start()
    got = queue.get()
    proc.join()
    return got


def main() -> int:
    from pgmarl_sumo.sumo_nets import scenario_path

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", type=Path, default=None, help="a .sumocfg (default: district10)")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    cfg = args.scenario or scenario_path("district10")
    best = {"binary": float("inf"), "cached": float("inf"), "libsumo": float("inf")}
    seen = set()
    for _ in range(args.repeats):
        for name in best:
            start = time.perf_counter()
            if name == "binary":
                preflight._checked.cache_clear()
                start = time.perf_counter()
                info = check_scenario(cfg)
                seen.add((info.begin_s, info.step_length_s))
            elif name == "cached":
                check_scenario(cfg)
            else:
                seen.add(libsumo_preflight(cfg))
            best[name] = min(best[name], time.perf_counter() - start)
    print(f"{cfg.name}: best of {args.repeats}, wall seconds")
    for name, t in best.items():
        print(f"  {name:8s} {t:6.3f} s  ({t / best['binary']:.2f}x binary)")
    if len(seen) != 1:
        print(f"begin/step length disagree: {sorted(seen)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
