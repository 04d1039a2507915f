"""How the SUMO controllers scale with the fleet on a generated city.

Builds a seeded ``netgenerate --rand`` city (``--junctions``, default 1,500)
with random background traffic (``randomTrips.py``), then runs one episode
per fleet/task size and strategy through :func:`pgmarl_sumo.runs.sumo_run.run_scenario`
and prints, per row: controller seconds ÷ SUMO seconds (both from
``timing.csv``, measured in the same run), controller CPU per routing
decision, the loop's own share, tasks done, and the workers' peak RSS. Then
the growth exponent of controller time in the fleet size (least squares on
log–log) per strategy, and a workers row: the same jobs with 1 and 2 workers
(speed-up ÷ workers). ``vrp`` rows add the median seconds of its solves (``replan s``) and how
many it made. With ``--switch-margins 0,0.2`` each size runs once per
dispatch switching margin (``run --switch-margin``), and with ``--ties held,solver``
once per tie rule (``run --ties``), in the same run. With
``--repeats R`` each size runs R times (the same episodes) and a row shows the
run with the median controller ÷ SUMO ratio, the range of the R ratios after
it: SUMO's own time for one episode varies by up to 2× between runs on a
shared machine, and the ratio with it.

    python benchmarks/bench_scale.py                      # sizes 5/20 20/80 50/200 100/400
    python benchmarks/bench_scale.py --sizes 200/1000 --horizon 3600 --no-workers-row
    python benchmarks/bench_scale.py --sizes '' --workers-row 50/200 --workers-episodes 4

pgmarl uses a grid-trained policy (``pgmarl-sumo train --grid``), so no
training on the city is timed.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sumo

from pgmarl_sumo.runs.sumo_run import run_scenario
from pgmarl_sumo.sumo.config import RunConfig

TOOLS = Path(sumo.SUMO_HOME) / "tools"
BIN = Path(sumo.SUMO_HOME) / "bin"


def build_net(net: Path, junctions: int, seed: int) -> Path:
    """A random city's network (``netgenerate --rand``), written to ``net``."""
    subprocess.run([str(BIN / "netgenerate"), "--rand", "--rand.iterations", str(junctions),
                    "--seed", str(seed), "--default.lanenumber", "2", "--tls.guess", "true", "-o", str(net)],
                   check=True, capture_output=True)
    return net


def build_city(folder: Path, junctions: int, seed: int, horizon: float) -> Path:
    """A random city with background traffic; returns its .sumocfg."""
    net, trips = build_net(folder / "city.net.xml", junctions, seed), folder / "city.rou.xml"
    subprocess.run([sys.executable, str(TOOLS / "randomTrips.py"), "-n", str(net), "-r", str(trips),
                    "-o", str(folder / "city.trips.xml"),
                    "-e", str(horizon), "-p", "1.5", "--seed", str(seed), "--validate",
                    "--fringe-factor", "5"], check=True, capture_output=True)
    cfg = folder / "city.sumocfg"
    cfg.write_text(f'<configuration><input><net-file value="{net.name}"/>'
                   f'<route-files value="{trips.name}"/></input></configuration>\n')
    return cfg


def grid_policy(folder: Path) -> Path:
    out = folder / "grid.npz"
    subprocess.run([sys.executable, "-m", "pgmarl_sumo", "train", "--grid", "--out", str(out), "--quiet"],
                   check=True, capture_output=True)
    return out


def one_run(cfg: RunConfig) -> tuple[dict, float]:
    """Per strategy, summed over its episodes: controller, SUMO and loop seconds, decisions, tasks."""
    start = time.perf_counter()
    report = run_scenario(cfg, progress=False)
    wall = time.perf_counter() - start
    t = report.timing.groupby("strategy")[["compute_s", "sumo_s", "loop_s"]].sum()
    replan = report.timing.groupby("strategy").replan_median_s.median()
    e = report.episodes.groupby("strategy")
    rows = {}
    for s in cfg.strategies:
        errors = e.get_group(s)["error"].dropna().astype(str)
        rows[s] = {"controller_s": float(t.loc[s, "compute_s"]), "sumo_s": float(t.loc[s, "sumo_s"]),
                   "loop_s": float(t.loc[s, "loop_s"]), "decisions": int(e.get_group(s)["decisions"].sum()),
                   "done": int(e.get_group(s)["tasks_done"].sum()),
                   "makespan_s": float(e.get_group(s)["makespan_s"].mean()),
                   "unreachable": int(e.get_group(s)["tasks_unreachable"].sum()),
                   "replan_s": float(replan.get(s, np.nan)),
                   "replans": float(e.get_group(s)["replans"].sum()),
                   "error": "; ".join(x for x in errors if x)}
    return rows, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--junctions", type=int, default=1500)
    ap.add_argument("--sizes", default="5/20,20/80,50/200,100/400", help="FLEET/TASKS,...")
    ap.add_argument("--strategies", default="pgmarl,nexthop,hungarian-bfs-replan,vrp,sumo-taxi")
    ap.add_argument("--horizon", type=float, default=1800.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-workers-row", action="store_true")
    ap.add_argument("--workers-row", default="", help="FLEET/TASKS (default: the first size)")
    ap.add_argument("--workers-episodes", type=int, default=2, help="per strategy, workers row")
    ap.add_argument("--switch-margins", default="0",
                    help="the dispatch's switching margins, M,...: each size runs under each")
    ap.add_argument("--ties", default="held", help="the dispatch's tie rules, held and/or solver: each size "
                    "runs under each")
    ap.add_argument("--repeats", type=int, default=1,
                    help="runs of each size: a row is the run with the median ctrl/SUMO (range after it)")
    args = ap.parse_args()
    strategies = tuple(args.strategies.split(","))
    sizes = [tuple(map(int, s.split("/"))) for s in args.sizes.split(",") if s]
    rules = [(float(m), t) for m in args.switch_margins.split(",") for t in args.ties.split(",")]
    with tempfile.TemporaryDirectory(prefix="bench-scale-") as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        cfg_file = build_city(folder, args.junctions, args.seed, args.horizon)
        policy = grid_policy(folder) if "pgmarl" in strategies else None
        print(f"city: {args.junctions} junctions (built in {time.perf_counter() - t0:.1f} s)")
        print(f"{'fleet/tasks':>11} {'margin':>6} {'ties':>6} {'strategy':<22} {'ctrl/SUMO':>9} "
              f"{'loop/SUMO':>9} {'ms/decision':>11} {'done':>9} {'makespan':>8} {'wall s':>7} "
              f"{'replan s':>8} {'replans':>7}")
        controller: dict[tuple[str, float, str], list[tuple[int, float]]] = {}
        for fleet, tasks in sizes:
            for margin, ties in rules:
                cfg = RunConfig(scenario=cfg_file, fleet=fleet, tasks=tasks, strategies=strategies,
                                policy=policy, episodes=1, seed=args.seed, horizon_s=args.horizon, workers=2,
                                switch_margin=margin, ties=ties)
                runs = [one_run(cfg) for _ in range(args.repeats)]
                wall = float(np.mean([w for _, w in runs]))
                for s in strategies:
                    reps = [rows[s] for rows, _ in runs]
                    if any(r["error"] for r in reps):
                        print(f"{fleet:>5}/{tasks:<5} {margin:>6g} {ties:>6} {s:<22} "
                              f"failed: {reps[0]['error']}")
                        continue
                    ratios = [r["controller_s"] / r["sumo_s"] for r in reps]
                    r = reps[int(np.argsort(ratios)[len(ratios) // 2])]  # the median run
                    controller.setdefault((s, margin, ties), []).append((fleet, r["controller_s"]))
                    per = 1000 * r["controller_s"] / max(r["decisions"], 1)
                    ctrl, loop = r["controller_s"] / r["sumo_s"], r["loop_s"] / r["sumo_s"]
                    done = f"{r['done']:>4}+{r['unreachable']}u/{tasks:<3}"
                    spread = f"  ({min(ratios):.3f}–{max(ratios):.3f})" if len(ratios) > 1 else ""
                    replan = (f" {r['replan_s']:>8.3f} {r['replans']:>7.0f}" if np.isfinite(r["replan_s"])
                              else "")
                    print(f"{fleet:>5}/{tasks:<5} {margin:>6g} {ties:>6} {s:<22} {ctrl:>9.3f} {loop:>9.3f} "
                          f"{per:>11.3f} {done} {r['makespan_s']:>8.0f} {wall:>7.1f}{replan}{spread}")
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        print(f"peak RSS of a worker: {rss:.0f} MiB")
        for (s, margin, ties), points in controller.items():
            if len(points) >= 2:
                x, y = np.log([p[0] for p in points]), np.log([max(p[1], 1e-6) for p in points])
                print(f"growth exponent of controller time in fleet size, {s} (margin {margin:g}, "
                      f"ties {ties}): {np.polyfit(x, y, 1)[0]:.2f}")
        if not args.no_workers_row:
            fleet, tasks = tuple(map(int, args.workers_row.split("/"))) if args.workers_row else sizes[0]
            walls = []
            for workers in (1, 2):
                cfg = RunConfig(scenario=cfg_file, fleet=fleet, tasks=tasks, strategies=strategies,
                                policy=policy, episodes=args.workers_episodes, seed=args.seed,
                                horizon_s=args.horizon, workers=workers)
                walls.append(one_run(cfg)[1])
            jobs = len(strategies) * args.workers_episodes
            print(f"workers: {jobs} jobs of {fleet}/{tasks}: 1 worker {walls[0]:.1f} s, "
                  f"2 workers {walls[1]:.1f} s, efficiency {walls[0] / walls[1] / 2:.2f}")


if __name__ == "__main__":
    main()
