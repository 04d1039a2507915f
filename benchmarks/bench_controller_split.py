"""Where a SUMO controller's time goes: one bench_scale episode, in this process, with timers.

Builds the seeded city of ``bench_scale.py`` (same ``--junctions``, ``--seed``
and horizon), runs one episode of ``--strategy`` at ``--size`` through
:func:`pgmarl_sumo.sumo.worker.run_job`, and splits ``compute_s`` (the
controller's time in ``timing.csv``) into the calls that make it up. Timers
are wrapped round the router's field solves (the compiled search), the
cost-matrix gather, the Hungarian solver (scipy's ``linear_sum_assignment``),
libsumo's ``setRoute``/``setStop`` and the edge-by-edge decisions. The
library calls and the field search are the floor that no change to the dispatch removes; the
script prints it as a fraction of SUMO's time, next to ``compute_s / sumo_s``.
The timers' own cost counts in ``compute_s``. It also counts the dispatcher's target changes
and how many of them hand a vehicle back a task it held before (assignment churn under late
commitment).

    python benchmarks/bench_controller_split.py --strategy pgmarl --size 100/400
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).parent))

from bench_scale import build_city, grid_policy  # noqa: E402

from pgmarl_sumo.runs.sumo_run import plan_jobs  # noqa: E402
from pgmarl_sumo.sumo import controlled, controllers, routes, sim  # noqa: E402
from pgmarl_sumo.sumo.config import RunConfig, prepare  # noqa: E402
from pgmarl_sumo.sumo.worker import run_job  # noqa: E402

seconds: Counter = Counter()
calls: Counter = Counter()


def timed(owner, name: str, label: str) -> None:
    """Wrap ``owner.name`` so its wall time adds to ``seconds[label]``."""
    fn = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[label] += time.perf_counter() - t0
            calls[label] += 1

    setattr(owner, name, wrapper)


def timed_generator(owner, name: str, label: str) -> None:
    """Wrap the generator method ``owner.name``: the time to produce its decisions, not to apply them."""
    fn = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = list(fn(*args, **kwargs))
        seconds[label] += time.perf_counter() - t0
        calls[label] += 1
        yield from out

    setattr(owner, name, wrapper)


def count_target_changes(held: dict[int, list[int]]) -> None:
    """Note in ``held[v]`` each new target vehicle v is given."""
    assign = controlled.ControlledEpisode.assign

    def wrapper(self, v: int, k: int) -> None:
        if k >= 0 and (not held[v] or held[v][-1] != k):
            held[v].append(k)
        assign(self, v, k)

    controlled.ControlledEpisode.assign = wrapper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--strategy", default="pgmarl")
    ap.add_argument("--size", default="100/400", help="FLEET/TASKS")
    ap.add_argument("--junctions", type=int, default=1500)
    ap.add_argument("--horizon", type=float, default=1800.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--switch-margin", type=float, default=0.0, help="the dispatch's switching margin")
    ap.add_argument("--ties", default="held", choices=("held", "solver"), help="the dispatch's tie rule")
    args = ap.parse_args()
    fleet, tasks = map(int, args.size.split("/"))
    timed(routes.TurnRouter, "_solve", f"router: field solves (numba, {numba.get_num_threads()} threads)")
    timed(routes.TurnRouter, "cost_matrix", "router: cost matrices (solves included)")
    timed(controllers, "hungarian", "dispatch: hungarian (scipy)")
    timed(sim.Simulator, "set_route", "libsumo: setRoute")
    timed(sim.Simulator, "set_stop", "libsumo: setStop")
    timed(controlled.ControlledEpisode, "dispatch", "dispatch (all of it)")
    classes = [c for c in vars(controllers).values()
               if isinstance(c, type) and issubclass(c, controllers.Controller)]
    for name in ("start", "on_enter", "on_closure"):
        for cls in classes:
            if name in vars(cls):
                timed_generator(cls, name, f"decide: {name}")
    held: dict[int, list[int]] = defaultdict(list)
    count_target_changes(held)
    with tempfile.TemporaryDirectory(prefix="bench-split-") as tmp:
        folder = Path(tmp)
        cfg_file = build_city(folder, args.junctions, args.seed, args.horizon)
        policy = grid_policy(folder) if "pgmarl" in args.strategy else None
        cfg = RunConfig(scenario=cfg_file, fleet=fleet, tasks=tasks, strategies=(args.strategy,),
                        policy=policy, episodes=1, seed=args.seed, horizon_s=args.horizon, workers=1,
                        switch_margin=args.switch_margin, ties=args.ties)
        job = plan_jobs(prepare(cfg), folder / "work").jobs[0]
        r = run_job(job)
    sumo_s, compute_s = r["sumo_s"], r["compute_s"]
    print(f"{args.strategy} {args.size} on {args.junctions} junctions: {r['tasks_done']}/{tasks} tasks, "
          f"{r['decisions']} decisions, SUMO {sumo_s:.3f} s, controller {compute_s:.3f} s "
          f"({compute_s / sumo_s:.3f} of SUMO)")
    print(f"{'part':<42} {'calls':>6} {'seconds':>8} {'÷ SUMO':>7}")
    for label in sorted(seconds):
        print(f"{label:<42} {calls[label]:>6} {seconds[label]:>8.3f} {seconds[label] / sumo_s:>7.3f}")
    floor = sum(seconds[k] for k in seconds if "scipy" in k or "numba" in k or k.startswith("libsumo"))
    print(f"{'library calls and the field search':<42} {'':>6} {floor:>8.3f} {floor / sumo_s:>7.3f}")
    changes = sum(len(h) - 1 for h in held.values())
    back = sum(h[i] in h[:i - 1] for h in held.values() for i in range(2, len(h)))
    print(f"target changes after a vehicle's first target: {changes}, of them back to a task it held "
          f"before: {back}")


if __name__ == "__main__":
    main()
