"""``pgmarl-sumo run``: the inspection fleet in a SUMO scenario, every strategy on the same episodes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pgmarl_sumo.cli.common import (
    LEARNING,
    add_job_timeout,
    add_output_options,
    job_timeout,
    owning_out,
    scenario_path,
    synced,
)
from pgmarl_sumo.cli.options import add_options, values
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.runs.outputs import check_output

HELP = "the inspection fleet in a SUMO scenario, every strategy on the same episodes"

#: ``run``'s config options by help group, in the order ``--help`` shows them.
GROUPS: dict[str, list] = {
    "scenario": [("begin_s", "--begin"), "demand", "vclass", "vtype_file", "gui"],
    "fleet and tasks": ["fleet", "tasks", "tasks_file", "arrivals", "hotspots", ("service_s", "--service"),
                        ("horizon_s", "--horizon"), ("stall_s", "--stall")],
    "closures and information": ["worksites", "closure_info", "weight"],
    "strategies": ["strategies", "policy", "episodes", "seed", "commit", "switch_margin", "ties",
                   "taxi_dispatch", "objective", "vrp_effort", ("vrp_time_limit_s", "--vrp-time-limit"),
                   ("value_weight_s", "--value-weight")],
    "output": ["workers"],
    "training (when no --policy is given)": ["training", "sumo_shaping", ("q.episodes", "--train-episodes"),
                                             ("q.max_steps", "--train-max-steps"), *LEARNING],
}
RUN = [spec for specs in GROUPS.values() for spec in specs]


def default_out(scenario: Path) -> Path:
    """``--out`` when none is given: ``runs/`` and the scenario's name (``runs/district10``)."""
    return Path("runs") / Path(scenario).name.removesuffix(".sumocfg").removesuffix(".cfg")


def partial_dir(out: Path) -> Path:
    """The work folder of ``run --out OUT``: ``OUT.partial`` next to it."""
    return out.parent / f"{out.name}.partial"


def _default_out(args: argparse.Namespace) -> Path:
    """``--out`` when none is given, from the scenario (the manifest's, with ``--from-manifest``)."""
    if args.from_manifest:
        from pgmarl_sumo.runs.sumo_run import config_from_manifest

        return default_out(config_from_manifest(args.from_manifest).scenario)
    return default_out(scenario_path(args.scenario))


@owning_out(default=_default_out)  # OUT and OUT.partial are this run's until it ends
def _run(args: argparse.Namespace) -> int:
    from pgmarl_sumo.runs.executor import remove_work
    from pgmarl_sumo.runs.sumo_run import config_from_manifest, run_scenario
    from pgmarl_sumo.sumo.config import RunConfig
    from pgmarl_sumo.sumo.fleet_def import split_depots
    from pgmarl_sumo.sumo.rerouters import closure_source
    from pgmarl_sumo.sumo.sumo_options import split_sumo_args

    if args.retries < 0:
        raise InputError(f"--retries: must be at least 0, got {args.retries}")
    timeout = job_timeout(args)
    if args.from_manifest:
        cfg = config_from_manifest(args.from_manifest)
    else:
        scenario = scenario_path(args.scenario)
        closures = None  # the scenario's example schedule
        if args.closures or args.close:
            closures = ((closure_source(args.closures) or () if args.closures else ())
                        + closure_source(args.close))
        try:
            sumo_args = split_sumo_args(args.sumo_args)
        except ValueError as exc:
            raise InputError(f"--sumo-args: {exc}") from None
        cfg = RunConfig(scenario=scenario, closures=closures, sumo_args=sumo_args,
                        depots=split_depots(args.depots) if args.depots else (),
                        **values(RunConfig, synced(args), [*RUN, "rewards.gamma"]))
    out = check_output(args.out, overwrite=args.overwrite)
    work = partial_dir(out)
    report = run_scenario(cfg, progress=not args.quiet, work=work, resume=args.resume, retries=args.retries,
                          job_timeout=timeout)
    report.save(out, overwrite=args.overwrite)
    remove_work(work)
    for line in report.errors:
        print(f"pgmarl-sumo: episode failed: {line}", file=sys.stderr)
    print("\n".join([*report.verdict().headline(), f"report: {out / 'report.html'}"]))
    failed = report.episodes.groupby("strategy").error.apply(lambda e: (e.fillna("") != "").all())
    if failed.any():
        print(f"pgmarl-sumo: every episode of {', '.join(failed.index[failed])} failed", file=sys.stderr)
        return 1
    return 0


def register(sub) -> None:
    """Add the ``run`` command, its options in help groups."""
    from pgmarl_sumo.sumo.config import SUMO_STRATEGIES, RunConfig

    p = sub.add_parser("run", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.",
                       epilog="A scenario runs with its example closure schedule, the closures.csv beside "
                       "its .sumocfg (the bundled ones have one), unless --closures or --close is given. "
                       "An edge id starting with '-' is given as --close=-EDGE@BEGIN:END (or --close "
                       "-EDGE@BEGIN:END).")
    p.add_argument("scenario", nargs="?", help="a .sumocfg, or a bundled name (default: district10)")
    groups = {name: p.add_argument_group(name) for name in GROUPS}
    for name, specs in GROUPS.items():
        add_options(groups[name], RunConfig, specs, listing={"strategies": SUMO_STRATEGIES})
    groups["scenario"].add_argument(
        "--sumo-args", default="", metavar='"OPTIONS"',
        help='extra SUMO options, passed through and checked by the pre-flight, e.g. '
        '--sumo-args "--time-to-teleport -1"; the options the runner sets (--seed, --begin, --end, '
        '--scale, ...) and those that write files are refused, with the option to use instead')
    groups["fleet and tasks"].add_argument(
        "--depots", metavar="EDGE[:POS],...", help="fixed start points, one per vehicle (POS default: "
        "mid-edge; default: drawn per episode); ids starting with '-': --depots=-123#0,...")
    closures = groups["closures and information"]
    closures.add_argument("--closures", metavar="FILE|none",
                          help="closure schedule: CSV (target,begin_s,end_s) or rerouter XML; none: no "
                          "runtime closures (default: the closures.csv beside the scenario, if any)")
    closures.add_argument("--close", action="append", default=[], metavar="EDGE@BEGIN:END",
                          help="close an edge or lane during [BEGIN, END) s (repeatable; END empty: to the "
                          "end); street:NAME@BEGIN:END closes every edge of a street, both directions "
                          "(NAME a street name of the net, or one edge id of it: pgmarl-sumo edges "
                          "SCENARIO lists them)")
    output = groups["output"]
    add_output_options(output, None, shown="runs/ and the scenario's name, e.g. runs/district10")
    output.add_argument("--resume", action="store_true",
                        help="continue an interrupted run from OUT.partial/, computing only missing episodes")
    output.add_argument("--retries", type=int, default=0,
                        help="run an episode whose worker process died again, up to N times (default: 0)")
    add_job_timeout(output)
    output.add_argument("--from-manifest", type=Path, metavar="MANIFEST",
                        help="repeat the run a manifest.json records (its configuration; other run options "
                        "are ignored, --out/--overwrite/--quiet/--resume/--retries apply)")
    flags = {**p.get_default("_flags"), ("RunConfig", "sumo_args"): "--sumo-args"}
    p.set_defaults(func=_run, _flags=flags)
