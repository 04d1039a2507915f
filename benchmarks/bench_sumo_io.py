"""Per-step cost of reading vehicle state from SUMO: subscriptions vs getters (libsumo).

On the bundled district10 scenario with its background traffic (optionally
scaled with ``--scale``) plus a fleet of ``--fleet`` inspection vehicles, every
run simulates ``--steps`` steps with the same SUMO seed and the same fleet, so
the simulation is identical in every run; only the loop differs:

- ``step``: bare ``simulationStep`` (the baseline);
- ``track``: stepping plus the bookkeeping ``sub`` and ``get`` share (one
  ``simulation.subscribe`` for departures and arrivals, the tracked list),
  reading nothing: the read cost of ``sub``/``get`` is measured against it;
- ``sub``: ``vehicle.subscribe(v, [ROAD_ID, LANEPOSITION, SPEED, POSITION,
  DISTANCE])`` for each tracked vehicle on departure, one
  ``getAllSubscriptionResults()`` per step (as :mod:`pgmarl_sumo.sumo.episode`);
- ``get``: the same 5 values through the 5 per-vehicle getters, every step;
- ``traci step``: bare ``simulationStep`` through traci (socket to a sumo
  subprocess), for comparison with libsumo; ``--traci-reads`` adds traci
  ``track``/``sub``/``get`` for fleet+N (traci getters cost a round trip each).

Tracked vehicles are the fleet, then the fleet plus the first ``--vehicles`` background
vehicles on the road (a departing one replaces one that arrived), and, in a
third, every vehicle (the first tracks the fleet alone, as the episode loop
does). A digest of the values read must agree between ``sub`` and ``get`` (and
between repeats), or the script exits 1.

Only the loop (step + read) is timed, not start-up. libsumo holds one
simulation per process, so runs are sequential ``start``/``close`` cycles in
this process; each measurement is the best of ``--repeats`` runs, the modes
interleaved within a repeat.

    python benchmarks/bench_sumo_io.py [--steps 900] [--vehicles 50] [--fleet 3] [--scale 1]
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import sys
import time
from pathlib import Path

import numpy as np

SEED = 12345


def sumo_binary() -> str:
    import sumo

    return str(Path(sumo.SUMO_HOME) / "bin" / "sumo")


def command(args: argparse.Namespace) -> list[str]:
    from pgmarl_sumo.sumo_nets import scenario_path

    return [
        sumo_binary(), "-c", str(scenario_path()), "--seed", str(SEED), "--scale", str(args.scale),
        "--no-step-log", "true", "--no-warnings", "true", "--duration-log.statistics", "false",
        "--duration-log.disable", "true", "--ignore-route-errors", "true",
    ]


def fleet_plan(n: int) -> list[tuple[str, float, str, float]]:
    """(depot edge, pos, destination edge, pos) per fleet vehicle; seeded."""
    from pgmarl_sumo.sumo.adapter import load_network
    from pgmarl_sumo.sumo.rerouters import sumocfg_closures
    from pgmarl_sumo.sumo.tasks import sample_points
    from pgmarl_sumo.sumo_nets import scenario_path

    network = load_network(scenario_path())
    sumocfg_closures(scenario_path()).validate(network).apply(network, 0.0)  # the scenario's walls
    points = sample_points(network, 2 * n, np.random.default_rng(SEED))
    return [(*points[i], *points[n + i]) for i in range(n)]


def setup_fleet(sim, plan) -> None:
    """Insert the fleet; each drives to its destination and parks there (stays in the network)."""
    sim.vehicletype.copy("DEFAULT_VEHTYPE", "inspector")
    sim.vehicletype.setVehicleClass("inspector", "delivery")
    for i, (edge, pos, dest, dpos) in enumerate(plan):
        vid = f"insp{i}"
        sim.route.add(f"depot{i}", [edge])
        sim.vehicle.add(vid, f"depot{i}", typeID="inspector", depart="now", departPos=str(pos),
                        departLane="best")
        sim.vehicle.changeTarget(vid, dest)
        sim.vehicle.setStop(vid, dest, dpos, 0, 1e7)


def run_once(sim, args, plan, mode: str, n_background: int | None) -> tuple[float, int, str]:
    """One simulation; returns (loop seconds, vehicle-reads, digest of the values read)."""
    if mode.startswith("traci"):
        with contextlib.redirect_stdout(io.StringIO()):  # traci's "Retrying in 1 seconds"
            sim.start(command(args), label="bench")
    else:
        sim.start(command(args))
    try:
        setup_fleet(sim, plan)
        clock = time.process_time if args.clock == "cpu" else time.perf_counter
        child = child_cpu(sim) if mode.startswith("traci") and args.clock == "cpu" else None
        child0 = child() if child else 0.0
        try:
            elapsed, reads, digest = loop(sim, args, plan, mode.removeprefix("traci-"), n_background, clock)
        finally:
            child1 = child() if child else 0.0
        return elapsed + child1 - child0, reads, digest
    finally:
        sim.close()


def child_cpu(sim):
    """A function giving the CPU seconds of traci's sumo subprocess so far (Linux /proc)."""
    pid = sim.getConnection("bench")._process.pid
    tick = os.sysconf("SC_CLK_TCK")

    def cpu() -> float:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / tick  # utime, stime

    return cpu


def loop(sim, args, plan, mode: str, n_background: int | None, clock) -> tuple[float, int, str]:
    """The timed loop: (seconds on ``clock``, vehicle-reads, digest of the values read)."""
    import traci.constants as tc

    steps = args.steps
    elapsed = 0.0
    reads = 0
    digest = hashlib.sha256()
    if mode == "step":
        step = sim.simulationStep
        for _ in range(steps):
            t0 = clock()
            step()
            elapsed += clock() - t0
        return elapsed, 0, ""

    sim.simulation.subscribe([tc.VAR_DEPARTED_VEHICLES_IDS, tc.VAR_ARRIVED_VEHICLES_IDS])
    variables = [tc.VAR_ROAD_ID, tc.VAR_LANEPOSITION, tc.VAR_SPEED, tc.VAR_POSITION, tc.VAR_DISTANCE]
    veh = sim.vehicle
    subscribe, get_all = veh.subscribe, veh.getAllSubscriptionResults
    road, lanepos, speed, position, distance = (
        veh.getRoadID, veh.getLanePosition, veh.getSpeed, veh.getPosition, veh.getDistance)
    tracked: list[str] = []
    n_bg = 0
    limit = n_background if n_background is not None else 1 << 30
    for _ in range(steps):
        t0 = clock()
        sim.simulationStep()
        ev = sim.simulation.getSubscriptionResults()
        arrived = ev[tc.VAR_ARRIVED_VEHICLES_IDS]
        if arrived:
            gone = set(arrived)
            n_bg -= sum(1 for v in tracked if v in gone and not v.startswith("insp"))
            tracked = [v for v in tracked if v not in gone]
        for v in ev[tc.VAR_DEPARTED_VEHICLES_IDS]:
            fleet = v.startswith("insp")
            if fleet or n_bg < limit:
                tracked.append(v)
                n_bg += not fleet
                if mode == "sub":
                    subscribe(v, variables)
        if mode == "sub":
            res = get_all()
            state = [(v, r[tc.VAR_ROAD_ID], r[tc.VAR_LANEPOSITION], r[tc.VAR_SPEED],
                      r[tc.VAR_POSITION], r[tc.VAR_DISTANCE]) for v, r in res.items()]
        elif mode == "get":
            state = [(v, road(v), lanepos(v), speed(v), position(v), distance(v)) for v in tracked]
        else:  # track: the bookkeeping alone
            state = tracked
        elapsed += clock() - t0
        reads += len(state)
        if mode != "track":
            digest.update(repr(sorted(state)).encode())
    fleet_left = sum(v.startswith("insp") for v in tracked)
    if fleet_left != len(plan):
        raise RuntimeError(f"{mode}: {len(plan) - fleet_left} fleet vehicle(s) left the network")
    return elapsed, reads, digest.hexdigest()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=900, help="simulated steps per run (default 900)")
    p.add_argument("--vehicles", type=int, default=50,
                   help="background vehicles tracked besides the fleet (default 50)")
    p.add_argument("--fleet", type=int, default=3, help="fleet vehicles (default 3)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="SUMO --scale of the background traffic (default 1: as bundled)")
    p.add_argument("--repeats", type=int, default=5, help="runs per measurement, best kept (default 5)")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="cpu: CPU seconds of this process (plus traci's sumo subprocess), robust on a "
                        "shared machine; wall: elapsed time (default cpu)")
    p.add_argument("--no-traci", action="store_true", help="skip the traci runs")
    p.add_argument("--traci-reads", action="store_true",
                   help="also time traci sub/get for fleet+VEHICLES (traci getters are slow)")
    args = p.parse_args(argv)
    if args.steps < 1 or args.repeats < 1 or args.fleet < 1 or args.vehicles < 0 or args.scale <= 0:
        p.error("--steps, --repeats, --fleet and --scale must be positive, --vehicles non-negative")

    os.environ.pop("LIBSUMO_AS_TRACI", None)  # `import traci` below must be the socket client
    import libsumo
    import traci

    plan = fleet_plan(args.fleet)
    some = f"fleet+{args.vehicles}"
    configs = [("fleet", 0), (some, args.vehicles), ("all", None)]
    runs = [("step", libsumo, None, "step")]
    for label, n in configs:
        runs += [(f"{m} {label}", libsumo, n, m) for m in ("track", "sub", "get")]
    if not args.no_traci:
        runs.append(("traci step", traci, None, "traci-step"))
        if args.traci_reads:
            runs += [(f"traci {m} {some}", traci, args.vehicles, f"traci-{m}")
                     for m in ("track", "sub", "get")]

    best: dict[str, tuple[float, int, str]] = {}
    times: dict[str, list[float]] = {name: [] for name, *_ in runs}
    for _ in range(args.repeats):
        for name, sim, n, mode in runs:
            out = run_once(sim, args, plan, mode, n)
            times[name].append(out[0])
            if name in best and out[1:] != best[name][1:]:
                print(f"error: {name}: runs differ between repeats", file=sys.stderr)
                return 1
            if name not in best or out[0] < best[name][0]:
                best[name] = out

    groups = [("", label) for label, _ in configs]
    if args.traci_reads and not args.no_traci:
        groups.append(("traci ", some))
    ok = True
    for prefix, label in groups:
        if best[f"{prefix}sub {label}"][1:] != best[f"{prefix}get {label}"][1:]:
            print(f"error: {prefix}sub and get {label} read different values", file=sys.stderr)
            ok = False
    if len(groups) > 3 and best[f"traci sub {some}"][1:] != best[f"sub {some}"][1:]:
        print("error: traci and libsumo read different values", file=sys.stderr)
        ok = False

    s = args.steps
    step = best["step"][0]
    print(f"district10, {s} steps, SUMO seed {SEED}, --scale {args.scale:g}, fleet {args.fleet}; "
          f"best of {args.repeats}; {args.clock} seconds of the loop only (no start-up)")
    print("x step: loop / libsumo pure stepping; track: stepping + the bookkeeping sub and get share;")
    print("read: loop minus track of the same vehicles; median/best: spread over the repeats")
    print()
    print(f"{'run':<22} {'K mean':>7} {'seconds':>8} {'us/step':>8} {'x step':>7} "
          f"{'read us/step':>12} {'read us/veh':>11} {'median/best':>11}")
    for name, _, _, mode in runs:
        sec, reads, _ = best[name]
        kind = mode.removeprefix("traci-")
        k = f"{reads / s:7.1f}" if kind != "step" else f"{'-':>7}"
        read, per_veh = f"{'-':>12}", f"{'-':>11}"
        if kind in ("sub", "get"):
            net = (sec - best[name.replace(kind, "track", 1)][0]) / s * 1e6
            read, per_veh = f"{net:12.1f}", f"{net / (reads / s):11.2f}"
        print(f"{name:<22} {k} {sec:8.3f} {sec / s * 1e6:8.1f} {sec / step:7.2f} {read} {per_veh} "
              f"{float(np.median(times[name])) / sec:11.2f}")
    print()
    print(f"{'ratio':<30} {'loop':>6} {'read only':>10}")
    for prefix, label in groups:
        ta, tb, t0 = (best[f"{prefix}{m} {label}"][0] for m in ("sub", "get", "track"))
        read = f"{(tb - t0) / (ta - t0):10.2f}" if ta > t0 and tb > t0 else f"{'n/a':>10}"
        noise = "  (noise: a read cost under 10% of track)" if min(ta, tb) - t0 < 0.1 * t0 else ""
        print(f"{prefix + 'get/sub ' + label:<30} {tb / ta:6.2f} {read}{noise}")
    if "traci step" in best:
        print(f"{'traci step / libsumo step':<30} {best['traci step'][0] / step:6.2f} {'-':>10}")
    print()
    print("values read by sub and get identical: " + ("yes" if ok else "NO"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
