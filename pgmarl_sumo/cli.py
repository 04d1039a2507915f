"""``pgmarl-sumo``: a thin command line over the Python API.

Bad input ends with one line on stderr naming the input and exit code 2.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np

from pgmarl_sumo.ablation import register_cli as register_ablate
from pgmarl_sumo.errors import InputError
from pgmarl_sumo.registry import describe, strategy_names
from pgmarl_sumo.replay_cli import register_cli as register_replay


def _paper(args: argparse.Namespace) -> None:
    from pgmarl_sumo.experiment import PaperConfig, run_paper
    from pgmarl_sumo.grid import load_scenarios
    from pgmarl_sumo.qlearning import QConfig
    from pgmarl_sumo.rewards import RewardConfig

    scenarios = load_scenarios(args.scenarios) if args.scenarios else None
    q = QConfig(episodes=args.episodes, state_kind=args.state, sensing=args.sensing,
                alpha_end=args.alpha_end)
    cfg = PaperConfig(tests=args.tests, seed=args.seed, q=q,
                      rewards=RewardConfig(shaping=args.shaping, gamma=q.gamma))
    report = run_paper(cfg, scenarios, progress=not args.quiet)
    out = report.save(args.out)
    print(f"wrote {out}")


def _scenario(arg: str | None) -> Path:
    """A ``.sumocfg`` path, or a bundled scenario name, or the default district."""
    from sumo_nets import BUNDLED, scenario_path

    if arg is None or arg in BUNDLED:
        return scenario_path(*(() if arg is None else (arg,)))
    path = Path(arg)
    if not path.exists():
        raise InputError(f"{path}: scenario file not found (bundled: {', '.join(BUNDLED)})")
    return path


def _run(args: argparse.Namespace) -> None:
    from pgmarl_sumo.closures import parse_close_option
    from pgmarl_sumo.sumo.closures import load_closures
    from pgmarl_sumo.sumo.fleet_def import split_depots
    from pgmarl_sumo.sumo.run import RunConfig, default_closures, run_scenario

    scenario = _scenario(args.scenario)
    closures = tuple(load_closures(args.closures)) if args.closures else ()
    closures += tuple(parse_close_option(c) for c in args.close)
    if args.scenario is None and not args.closures and not args.close:
        closures = default_closures(scenario)
    strategies = tuple(s.strip() for s in args.strategies.split(",") if s.strip())
    cfg = RunConfig(
        scenario=scenario, fleet=args.fleet, tasks=args.tasks, tasks_file=args.tasks_file,
        strategies=strategies, closures=closures, policy=args.policy, episodes=args.episodes,
        seed=args.seed, horizon_s=args.horizon, service_s=args.service, train_episodes=args.train_episodes,
        workers=args.workers, gui=args.gui, taxi_dispatch=args.taxi_dispatch, commit=args.commit,
        begin_s=args.begin, sumo_args=tuple(shlex.split(args.sumo_args)), stall_s=args.stall,
        vclass=args.vclass, vtype_file=args.vtype_file,
        depots=split_depots(args.depots) if args.depots else (),
    )
    report = run_scenario(cfg, progress=not args.quiet)
    out = report.save(args.out)
    for line in report.errors:
        print(f"pgmarl-sumo: episode failed: {line}", file=sys.stderr)
    print(f"wrote {out}")


def _train(args: argparse.Namespace) -> None:
    from pgmarl_sumo.grid import PAPER_MAP, GridMap, sample_scenario
    from pgmarl_sumo.policies import QPolicy
    from pgmarl_sumo.policy_file import save_policy
    from pgmarl_sumo.qlearning import QConfig, train
    from pgmarl_sumo.rewards import RewardConfig

    q_cfg = QConfig(episodes=args.episodes, state_kind=args.state, sensing=args.sensing,
                    alpha_end=args.alpha_end)
    rewards = RewardConfig(shaping=args.shaping, gamma=q_cfg.gamma)
    rng = np.random.default_rng(args.seed)
    if args.grid or args.scenario is None and args.grid is None:
        grid = GridMap(PAPER_MAP)

        def sampler(r):
            s = sample_scenario(grid, args.fleet, args.tasks, r)
            return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

        where = "grid"
    else:
        from pgmarl_sumo.sumo.adapter import load_network
        from pgmarl_sumo.sumo.closures import sumocfg_closures

        scenario = _scenario(args.scenario)
        network = load_network(scenario)
        sumocfg_closures(scenario).validate(network).apply(network, 0.0)
        topo = network.topology
        pool = topo.largest_component()

        def sampler(r):
            pick = r.choice(pool, size=args.fleet + args.tasks, replace=False)
            return topo, pick[: args.fleet], pick[args.fleet :]

        where = str(scenario)
    q, log = train(sampler, args.fleet, q_cfg, rewards, rng, progress=not args.quiet)
    save_policy(args.out, QPolicy(q, q_cfg), rewards, where)
    last = log.tail(100)
    print(f"wrote {args.out} (last 100 training episodes: success {last.success.mean():.0%}, "
          f"mean collisions {last.collisions.mean():.1f})")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pgmarl-sumo", description="Inspection-fleet scheduling: PG-MARL versus planners, on the "
        "paper's grid and in SUMO districts with runtime closures.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("paper", help="the paper's grid experiment (Figures 2-6)")
    p.add_argument("--episodes", type=int, default=2500, help="training episodes (2500)")
    p.add_argument("--tests", type=int, default=50, help="sampled test scenarios (50)")
    p.add_argument("--seed", type=int, default=0, help="master seed (0)")
    p.add_argument("--scenarios", type=Path, help="evaluate on the scenarios of this JSON file")
    p.add_argument("--shaping", choices=("paper", "ng", "none"), default="paper")
    p.add_argument("--state", choices=("target-sign", "next-hop-sign"), default="target-sign")
    p.add_argument("--sensing", choices=("static", "static+teammates"), default="static")
    p.add_argument("--alpha-end", type=float, default=None,
                   help="decay the learning rate linearly from 0.1 to this (default: constant, as the paper)")
    p.add_argument("--out", type=Path, default=Path("runs/paper"), help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_paper)

    p = sub.add_parser("run", help="the inspection fleet in a SUMO scenario")
    p.add_argument("scenario", nargs="?", help="a .sumocfg, or a bundled name (default: district10 "
                   "with its example closure schedule)")
    p.add_argument("--fleet", type=int, default=3, help="inspection vehicles (3)")
    p.add_argument("--tasks", type=int, default=6, help="tasks drawn per episode (6)")
    p.add_argument("--tasks-file", type=Path, help="tasks CSV: task_id,edge,pos,service_s")
    p.add_argument("--strategies", default=",".join(strategy_names("sumo")),
                   help=f"comma-separated, from: {describe('sumo')}")
    p.add_argument("--closures", type=Path,
                   help="closure schedule: CSV (target,begin_s,end_s) or rerouter XML")
    p.add_argument("--close", action="append", default=[], metavar="EDGE@BEGIN:END",
                   help="close an edge or lane during [BEGIN, END) s (repeatable)")
    p.add_argument("--policy", type=Path, help="a trained policy file (default: train one first)")
    p.add_argument("--episodes", type=int, default=5, help="episodes per strategy (5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--horizon", type=float, default=1800.0, help="simulated seconds (1800)")
    p.add_argument("--service", type=float, default=30.0, help="inspection time of drawn tasks, s (30)")
    p.add_argument("--train-episodes", type=int, default=2500, help="training episodes without --policy")
    p.add_argument("--workers", type=int, default=0, help="worker processes (0: one per core)")
    p.add_argument("--vclass", default="delivery", help="the fleet's SUMO vehicle class (delivery)")
    p.add_argument("--vtype-file", type=Path, help="SUMO additional file with the fleet's one <vType> "
                   "(its vClass replaces --vclass)")
    p.add_argument("--depots", metavar="EDGE[:POS],...", help="fixed start points, one per vehicle "
                   "(default: drawn per episode); ids may begin with '-': write --depots=-123#0,...")
    p.add_argument("--begin", type=float, help="SUMO time to start at (default: the scenario's begin)")
    p.add_argument("--sumo-args", default="", metavar='"OPTIONS"',
                   help='extra SUMO options, passed through, e.g. --sumo-args "--time-to-teleport -1"')
    p.add_argument("--stall", type=float, default=300.0,
                   help="a fleet vehicle standing still this long (s) on its way gives its task back (300)")
    p.add_argument("--commit", choices=("late", "dispatch"), default="late",
                   help="when a vehicle keeps its task, for every strategy: late (until its service stop is "
                   "set it may be re-assigned) or dispatch (once assigned) (late)")
    p.add_argument("--taxi-dispatch", default="greedy",
                   choices=("greedy", "greedyClosest", "greedyShared", "routeExtension"))
    p.add_argument("--gui", action="store_true", help="watch it in sumo-gui (needs a display)")
    p.add_argument("--out", type=Path, default=Path("runs/sumo"), help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)

    p = sub.add_parser("train", help="train a PG-MARL policy file")
    p.add_argument("scenario", nargs="?", help="a .sumocfg or bundled name; without it, the paper's grid")
    p.add_argument("--grid", action="store_true", default=None, help="train on the paper's grid")
    p.add_argument("--episodes", type=int, default=2500)
    p.add_argument("--fleet", type=int, default=3)
    p.add_argument("--tasks", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shaping", choices=("paper", "ng", "none"), default="paper")
    p.add_argument("--state", choices=("target-sign", "next-hop-sign"), default="next-hop-sign")
    p.add_argument("--sensing", choices=("static", "static+teammates"), default="static+teammates")
    p.add_argument("--alpha-end", type=float, default=0.01,
                   help="final learning rate; α decays linearly from 0.1 (0.01)")
    p.add_argument("--out", type=Path, default=Path("policy.npz"))
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_train)
    register_ablate(sub)
    register_replay(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except InputError as exc:
        print(f"pgmarl-sumo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pgmarl-sumo: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
