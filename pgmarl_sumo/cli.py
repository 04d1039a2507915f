"""``pgmarl-sumo``: a thin command line over the Python API.

Options come from the config dataclasses (:mod:`pgmarl_sumo.options`), so
defaults and help have one home. Bad input ends with one line on stderr
naming the input (the option, for a config field) and exit code 2, before any
compute and with no output written; the output location is checked first
(:mod:`pgmarl_sumo.outputs`). Ctrl-C exits 130 and SIGTERM 143, stopping the
workers; the finished jobs of ``run`` stay in ``OUT.partial/`` for ``--resume``.

Size: one small handler per subcommand plus the option tables; each handler
only builds a config and calls the API.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import threading
from importlib import metadata
from pathlib import Path

from pgmarl_sumo.ablation import register_cli as register_ablate
from pgmarl_sumo.backends import add_backend_options, backend_options
from pgmarl_sumo.errors import InputError
from pgmarl_sumo.executor import JobFailed
from pgmarl_sumo.options import add_options, values
from pgmarl_sumo.outputs import check_output
from pgmarl_sumo.replay_cli import register_cli as register_replay
from pgmarl_sumo.sumo.sweep import register_cli as register_sweep

#: Options of the Q-learning and reward configs shared by ``paper``, ``run`` and ``train``.
LEARNING = [("q.state_kind", "--state"), "q.sensing", "q.alpha", "q.alpha_end", "q.gamma", "q.eps_start",
            "q.eps_end", "q.shared_table", "rewards.shaping", "rewards.eta",
            ("rewards.task", "--reward-task"), ("rewards.collision", "--reward-collision"),
            ("rewards.step", "--reward-step")]
PAPER = ["tests", "seed", ("n_agents", "--fleet"), ("n_tasks", "--tasks"), "max_steps", "strategies",
         "variant", ("q.episodes", "--episodes"), *LEARNING]
RUN = ["fleet", "tasks", "tasks_file", "strategies", "policy", "episodes", "seed", ("horizon_s", "--horizon"),
       ("service_s", "--service"), ("q.episodes", "--train-episodes"), ("q.max_steps", "--train-max-steps"),
       *LEARNING, "workers", "taxi_dispatch", "gui", "commit", ("stall_s", "--stall"), ("begin_s", "--begin"),
       "demand", "closure_info", "weight", "switch_margin", "ties", "training", "sumo_shaping", "vclass",
       "vtype_file"]
TRAIN = ["fleet", "tasks", "seed", ("q.episodes", "--episodes"), ("q.max_steps", "--max-steps"), *LEARNING]
#: train --in-sumo: the rollouts' episode settings
TRAIN_SUMO = [("horizon_s", "--horizon"), ("service_s", "--service"), "workers", "commit", "switch_margin",
              "ties", "sumo_shaping", "demand", "decision_window_s"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that workers are stopped and temporary files removed."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _synced(args: argparse.Namespace, *, steps: str | None = None) -> argparse.Namespace:
    """γ has one option: the rewards' ng shaping uses the Q-learning γ; ``steps`` names the step cap."""
    args.rewards__gamma = args.q__gamma
    if steps:
        args.q__max_steps = getattr(args, steps)
    return args


def _paper(args: argparse.Namespace) -> None:
    from pgmarl_sumo.experiment import PaperConfig, run_paper
    from pgmarl_sumo.grid import load_scenarios

    out = check_output(args.out, overwrite=args.overwrite)
    run = backend_options(args)
    cfg = PaperConfig(**values(PaperConfig, _synced(args, steps="max_steps"),
                               [*PAPER, "q.max_steps", "rewards.gamma"]))
    scenarios = load_scenarios(args.scenarios) if args.scenarios else None
    report = run_paper(cfg, scenarios, progress=not args.quiet, **run)
    print(f"wrote {report.save(out, overwrite=args.overwrite)}")


def _scenario(arg: str | None) -> Path:
    """A ``.sumocfg`` path, or a bundled scenario name, or the default district."""
    from sumo_nets import BUNDLED, scenario_path

    if arg is None or arg in BUNDLED:
        return scenario_path(*(() if arg is None else (arg,)))
    path = Path(arg)
    if not path.exists():
        raise InputError(f"{path}: scenario file not found (bundled: {', '.join(BUNDLED)})")
    return path


def partial_dir(out: Path) -> Path:
    """The work folder of ``run --out OUT``: ``OUT.partial`` next to it."""
    return out.parent / f"{out.name}.partial"


def _run(args: argparse.Namespace) -> int:
    from pgmarl_sumo.closures import parse_close_option
    from pgmarl_sumo.executor import remove_work
    from pgmarl_sumo.sumo.closures import load_closures
    from pgmarl_sumo.sumo.fleet_def import split_depots
    from pgmarl_sumo.sumo.plan import RunConfig
    from pgmarl_sumo.sumo.run import config_from_manifest, default_closures, run_scenario
    from pgmarl_sumo.validation import MAX_TABLE_BYTES, check_file_size
    from sumo_nets import BUNDLED

    out = check_output(args.out, overwrite=args.overwrite)
    if args.retries < 0:
        raise InputError(f"--retries: must be at least 0, got {args.retries}")
    scenario = _scenario(args.scenario)
    for path, what in ((args.closures, "closures file"), (args.tasks_file, "tasks file")):
        if path is not None:
            check_file_size(path, what, MAX_TABLE_BYTES)
    closures = tuple(load_closures(args.closures)) if args.closures else ()
    closures += tuple(parse_close_option(c) for c in args.close)
    if (args.scenario is None or args.scenario in BUNDLED) and not args.closures and not args.close:
        closures = default_closures(scenario)
    cfg = RunConfig(scenario=scenario, closures=closures, sumo_args=tuple(shlex.split(args.sumo_args)),
                    depots=split_depots(args.depots) if args.depots else (),
                    **values(RunConfig, _synced(args), [*RUN, "rewards.gamma"]))
    if args.from_manifest:
        cfg = config_from_manifest(args.from_manifest)
    work = partial_dir(out)
    report = run_scenario(cfg, progress=not args.quiet, work=work, resume=args.resume, retries=args.retries)
    report.save(out, overwrite=args.overwrite)
    remove_work(work)
    for line in report.errors:
        print(f"pgmarl-sumo: episode failed: {line}", file=sys.stderr)
    print(f"wrote {out}")
    failed = report.episodes.groupby("strategy").error.apply(lambda e: (e.fillna("") != "").all())
    if failed.any():
        print(f"pgmarl-sumo: every episode of {', '.join(failed.index[failed])} failed", file=sys.stderr)
        return 1
    return 0


def _train(args: argparse.Namespace) -> None:
    import numpy as np

    from pgmarl_sumo.experiment import PaperConfig
    from pgmarl_sumo.grid import GridMap, sample_scenario
    from pgmarl_sumo.policies import QPolicy
    from pgmarl_sumo.policy_file import save_policy
    from pgmarl_sumo.qlearning import train
    from pgmarl_sumo.sumo.plan import RunConfig
    from pgmarl_sumo.sumo.run import train_policy

    out = check_output(args.out, overwrite=args.overwrite, kind="file")
    kw = values(RunConfig, _synced(args), [*TRAIN, *TRAIN_SUMO, "rewards.gamma"])
    if args.in_sumo:
        from pgmarl_sumo.sumo.learn import train_policy_in_sumo

        if args.grid or args.scenario is None:
            raise InputError("--in-sumo: name the SUMO scenario to train in")
        cfg = RunConfig(scenario=_scenario(args.scenario), **kw)
        log = train_policy_in_sumo(cfg, out, yielding=args.yield_rule, progress=not args.quiet)
        last = log.tail(max(1, len(log) // 10))
        print(f"wrote {out} ({len(log)} SUMO episodes in {log.attrs['train_s']:.0f} s; last {len(last)}: "
              f"tasks done {last.tasks_done.mean():.1f}, conflicts {last.conflicts.mean():.1f}, "
              f"decisions {last.decisions.mean():.0f})")
        return
    if args.grid or args.scenario is None and args.grid is None:
        cfg = PaperConfig(n_agents=kw["fleet"], n_tasks=kw["tasks"], seed=kw["seed"], q=kw["q"],
                          rewards=kw["rewards"], max_steps=kw["q"].max_steps)
        grid = GridMap(cfg.map)

        def sampler(r):
            s = sample_scenario(grid, cfg.n_agents, cfg.n_tasks, r)
            return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

        sampler(np.random.default_rng(0))  # refuse a fleet the map cannot hold before training
        q, log = train(sampler, cfg.n_agents, cfg.q, cfg.rewards, np.random.default_rng(cfg.seed),
                       progress=not args.quiet)
        save_policy(out, QPolicy(q, cfg.q), cfg.rewards, "grid")
        last = log.tail(100)
        tail = f" (last 100 training episodes: success {last.success.mean():.0%}, " \
               f"mean collisions {last.collisions.mean():.1f})"
    else:
        from pgmarl_sumo.sumo.adapter import load_network
        from pgmarl_sumo.sumo.closures import sumocfg_closures

        cfg = RunConfig(scenario=_scenario(args.scenario), **kw)
        network = load_network(cfg.scenario, vclass=cfg.vclass)
        sumocfg_closures(cfg.scenario).validate(network).apply(network, 0.0)
        train_policy(cfg, network, out, progress=not args.quiet)
        tail = ""
    print(f"wrote {out}{tail}")


def _out(p: argparse.ArgumentParser, default: str, what: str = "output folder") -> None:
    p.add_argument("--out", default=default, help=f"{what} (default: {default})")
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace an existing {what} this tool wrote (others are never replaced)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    from pgmarl_sumo.experiment import PaperConfig
    from pgmarl_sumo.policies import ALL_STRATEGIES
    from pgmarl_sumo.sumo.plan import SUMO_STRATEGIES, RunConfig

    parser = Parser(
        prog="pgmarl-sumo", description="Inspection-fleet scheduling: PG-MARL versus planners, on the "
        "paper's grid and in SUMO districts with runtime closures.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("paper", help="the paper's grid experiment (Figures 2-6)")
    from pgmarl_sumo.ablation import VARIANTS

    add_options(p, PaperConfig, PAPER, listing={"strategies": ALL_STRATEGIES, "variant": tuple(VARIANTS)})
    p.add_argument("--scenarios", type=Path, help="evaluate on the scenarios of this JSON file")
    add_backend_options(p, "the strategies' evaluations")
    _out(p, "runs/paper")
    p.set_defaults(func=_paper)

    p = sub.add_parser("run", help="the inspection fleet in a SUMO scenario",
                       epilog="A bundled scenario (or none: district10) runs with its example closure "
                       "schedule sumo_nets/NAME/closures.csv unless --closures or --close is given; a "
                       ".sumocfg path runs with its own rerouters only. An edge id starting with '-' is "
                       "given as --close=-EDGE@BEGIN:END (or --close -EDGE@BEGIN:END).")
    p.add_argument("scenario", nargs="?", help="a .sumocfg, or a bundled name (default: district10)")
    add_options(p, RunConfig, RUN, listing={"strategies": SUMO_STRATEGIES})
    p.add_argument("--closures", type=Path,
                   help="closure schedule: CSV (target,begin_s,end_s) or rerouter XML")
    p.add_argument("--close", action="append", default=[], metavar="EDGE@BEGIN:END",
                   help="close an edge or lane during [BEGIN, END) s (repeatable; END empty: to the end)")
    p.add_argument("--from-manifest", type=Path, metavar="MANIFEST",
                   help="repeat the run a manifest.json records (its configuration; other run options "
                   "are ignored, --out/--overwrite/--quiet/--resume/--retries apply)")
    p.add_argument("--sumo-args", default="", metavar='"OPTIONS"',
                   help='extra SUMO options, passed through and checked by the pre-flight, e.g. '
                   '--sumo-args "--time-to-teleport -1"')
    p.add_argument("--depots", metavar="EDGE[:POS],...", help="fixed start points, one per vehicle (POS "
                   "default: mid-edge; default: drawn per episode); ids starting with '-': "
                   "--depots=-123#0,...")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from OUT.partial/, computing only missing episodes")
    p.add_argument("--retries", type=int, default=0,
                   help="run an episode whose worker process died again, up to N times (default: 0)")
    _out(p, "runs/sumo")
    p.set_defaults(func=_run)

    p = sub.add_parser("train", help="train a PG-MARL policy file (defaults: run's training)")
    p.add_argument("scenario", nargs="?", help="a .sumocfg or bundled name; without it, the paper's grid")
    p.add_argument("--grid", action="store_true", default=None, help="train on the paper's grid")
    flags = add_options(p, RunConfig, TRAIN)
    p.add_argument("--in-sumo", action="store_true",
                   help="learn from SumoFleetEnv rollouts in the scenario itself (worker processes); the "
                   "table then drives --strategies pgmarl-learned-yield (or pgmarl with --yield-rule)")
    p.add_argument("--yield-rule", action="store_true",
                   help="with --in-sumo: keep the hand-written yielding rule while learning")
    flags.update(add_options(p.add_argument_group("--in-sumo rollouts"), RunConfig, TRAIN_SUMO))
    p.set_defaults(_flags={**flags, **{("PaperConfig", f): flags[("RunConfig", g)] for f, g in
                                       (("n_agents", "fleet"), ("n_tasks", "tasks"), ("seed", "seed"))}})
    _out(p, "policy.npz", "policy file")
    p.set_defaults(func=_train)
    register_ablate(sub)
    register_replay(sub)
    register_sweep(sub)
    return parser


def _version() -> str:
    try:
        return metadata.version("pgmarl-sumo")
    except metadata.PackageNotFoundError:
        return "unknown"


def _join_dash_values(argv: list[str]) -> list[str]:
    """``--close -EDGE@…`` as ``--close=-EDGE@…`` (argparse reads a leading '-' as an option)."""
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a == "--close":
            value = next(it, None)
            if value is not None and value.startswith("-") and "@" in value:
                out.append(f"--close={value}")
                continue
            out += [a] if value is None else [a, value]
        else:
            out.append(a)
    return out


def _message(exc: InputError, args: argparse.Namespace) -> str:
    from pgmarl_sumo.validation import ConfigError

    if isinstance(exc, ConfigError):
        flag = getattr(args, "_flags", {}).get((exc.owner, exc.field))
        if flag:
            return f"{flag}: {exc.problem}"
    return str(exc)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = _join_dash_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed in one line
        return exc.code if isinstance(exc.code, int) else 2
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return args.func(args) or 0
    except InputError as exc:
        print(f"pgmarl-sumo: error: {_message(exc, args)}", file=sys.stderr)
        return 2
    except JobFailed as exc:
        print(f"pgmarl-sumo: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a disk that fills up or goes read-only while writing
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"pgmarl-sumo: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except Terminated:
        print("pgmarl-sumo: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("pgmarl-sumo: interrupted", file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
